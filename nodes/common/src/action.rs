//! A ROS 2 action server host that never blocks on a client: the goal, cancel and result services are
//! polled ([`ActionHost::poll`]), results are stored and sent when the client asks (before or after the
//! goal ends), and kept for `result_timeout` for late or lost clients. A client that disappears
//! mid-goal therefore costs nothing but a stored result.
//!
//! ros2-client's `AsyncActionServer` waits inside `send_result_response` until the client requests the
//! result (forever, if it is gone) and loses result requests when two goals end concurrently; this host
//! replaces it on top of the same `ActionServer` endpoints (names, types and QoS as rclpy expects).
//!
//! Goal status semantics follow rcl_action: accepted → executing → (canceling →) succeeded / aborted /
//! canceled; the status array is published on every change; a result request for an unknown goal is
//! answered with status UNKNOWN; cancel requests follow `action_msgs/srv/CancelGoal` (zero id / zero stamp
//! rules) and answer UNKNOWN_GOAL_ID / GOAL_TERMINATED when nothing can be canceled.

use crate::runtime::Logger;
use ros2_client::{
    action::{
        ActionServer, GetResultResponse, GoalEndStatus, GoalId, GoalInfo, GoalStatusEnum,
        SendGoalResponse,
    },
    action_msgs::{CancelGoalResponse, CancelGoalResponseEnum, GoalStatus, GoalStatusArray},
    builtin_interfaces::Time,
    Message, RmwRequestId,
};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// What the node must decide on.
pub enum ActionEvent<G> {
    /// A new goal: call [`ActionHost::accept`] or [`ActionHost::reject`] with `req`.
    NewGoal {
        req: RmwRequestId,
        id: GoalId,
        goal: G,
    },
    /// These goals were moved to CANCELING (the client was answered); stop them and
    /// [`ActionHost::finish`] them as canceled.
    Cancel(Vec<GoalId>),
}

struct Goal<R> {
    status: GoalStatusEnum,
    stamp: Time,
    result: Option<R>,
    ended: Option<Instant>,
}

/// `action_msgs/srv/CancelGoal_Request`, readable (ros2-client's has a private field).
#[derive(Serialize, Deserialize)]
struct CancelRequest {
    goal_info: GoalInfo,
}

fn is_terminal(s: GoalStatusEnum) -> bool {
    matches!(
        s,
        GoalStatusEnum::Succeeded | GoalStatusEnum::Canceled | GoalStatusEnum::Aborted
    )
}

/// Short text of a goal id (first 8 hex digits of the UUID), for logs.
pub fn goal_label(id: &GoalId) -> String {
    format!("{id:?}").chars().take(8).collect()
}

/// Hosts one action. `G`, `R`, `F`: goal, result and feedback messages.
pub struct ActionHost<G, R, F>
where
    G: Message + Clone + 'static,
    R: Message + Clone + Default + 'static,
    F: Message + std::fmt::Debug + 'static,
{
    server: ActionServer<G, R, F>,
    goals: BTreeMap<GoalId, Goal<R>>,
    waiting: BTreeMap<GoalId, Vec<RmwRequestId>>,
    result_timeout: Duration,
    log: Logger,
}

impl<G, R, F> ActionHost<G, R, F>
where
    G: Message + Clone + 'static,
    R: Message + Clone + Default + 'static,
    F: Message + std::fmt::Debug + 'static,
{
    pub fn new(server: ActionServer<G, R, F>, result_timeout: Duration, log: Logger) -> Self {
        ActionHost {
            server,
            goals: BTreeMap::new(),
            waiting: BTreeMap::new(),
            result_timeout,
            log,
        }
    }

    /// Goals not yet in a terminal state.
    pub fn active(&self) -> Vec<GoalId> {
        self.goals
            .iter()
            .filter(|(_, g)| !is_terminal(g.status))
            .map(|(id, _)| *id)
            .collect()
    }

    pub fn status(&self, id: &GoalId) -> Option<GoalStatusEnum> {
        self.goals.get(id).map(|g| g.status)
    }

    fn publish_status(&self) {
        let list = GoalStatusArray {
            status_list: self
                .goals
                .iter()
                .map(|(id, g)| GoalStatus {
                    goal_info: GoalInfo {
                        goal_id: *id,
                        stamp: g.stamp,
                    },
                    status: g.status,
                })
                .collect(),
        };
        if let Err(e) = self.server.send_goal_statuses(list) {
            self.log
                .warn(format!("action status publish failed: {e:?}"));
        }
    }

    /// Handle pending requests once; returns what the node must act on. Never blocks.
    pub fn poll(&mut self) -> Vec<ActionEvent<G>> {
        let mut events = Vec::new();
        self.expire();
        // New goals.
        loop {
            match self.server.receive_goal() {
                Ok(Some((req, sg))) => {
                    if self.goals.contains_key(&sg.goal_id) {
                        self.log.warn(format!(
                            "goal {} was sent twice (same goal id): rejected the copy",
                            goal_label(&sg.goal_id)
                        ));
                        self.respond_goal(req, false);
                    } else {
                        events.push(ActionEvent::NewGoal {
                            req,
                            id: sg.goal_id,
                            goal: sg.goal,
                        });
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    self.log.warn(format!("bad goal request: {e:?}"));
                    break;
                }
            }
        }
        // Cancel requests.
        loop {
            match self.server.receive_cancel_request() {
                Ok(Some((req, cancel))) => {
                    if let Some(ids) = self.cancel(req, &cancel) {
                        events.push(ActionEvent::Cancel(ids));
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    self.log.warn(format!("bad cancel request: {e:?}"));
                    break;
                }
            }
        }
        // Result requests.
        loop {
            match self.server.receive_result_request() {
                Ok(Some((req, r))) => match self.goals.get(&r.goal_id) {
                    Some(Goal {
                        status,
                        result: Some(result),
                        ..
                    }) => self.send_result(req, *status, result.clone()),
                    Some(_) => self.waiting.entry(r.goal_id).or_default().push(req),
                    None => self.send_result(req, GoalStatusEnum::Unknown, R::default()),
                },
                Ok(None) => break,
                Err(e) => {
                    self.log.warn(format!("bad result request: {e:?}"));
                    break;
                }
            }
        }
        events
    }

    fn respond_goal(&self, req: RmwRequestId, accepted: bool) {
        let resp = SendGoalResponse {
            accepted,
            stamp: Time::now(),
        };
        if let Err(e) = self.server.send_goal_response(req, resp) {
            self.log.warn(format!("goal response failed: {e:?}"));
        }
    }

    fn send_result(&self, req: RmwRequestId, status: GoalStatusEnum, result: R) {
        if let Err(e) = self
            .server
            .send_result(req, GetResultResponse { status, result })
        {
            self.log.warn(format!("result response failed: {e:?}"));
        }
    }

    /// Accept a new goal (it starts EXECUTING right away: this host has no queue).
    pub fn accept(&mut self, req: RmwRequestId, id: GoalId) {
        self.goals.insert(
            id,
            Goal {
                status: GoalStatusEnum::Executing,
                stamp: Time::now(),
                result: None,
                ended: None,
            },
        );
        self.respond_goal(req, true);
        self.publish_status();
    }

    /// Reject a new goal (the client only sees `accepted = false`; log the reason).
    pub fn reject(&mut self, req: RmwRequestId) {
        self.respond_goal(req, false);
    }

    /// Publish feedback for an executing goal.
    pub fn feedback(&self, id: GoalId, feedback: F) {
        if let Err(e) = self.server.send_feedback(id, feedback) {
            self.log.warn(format!("feedback publish failed: {e:?}"));
        }
    }

    /// End a goal with its result; clients that asked already get it now, others when they ask.
    pub fn finish(&mut self, id: GoalId, end: GoalEndStatus, result: R) {
        let status = match end {
            GoalEndStatus::Succeeded => GoalStatusEnum::Succeeded,
            GoalEndStatus::Aborted => GoalStatusEnum::Aborted,
            GoalEndStatus::Canceled => GoalStatusEnum::Canceled,
        };
        let Some(g) = self.goals.get_mut(&id) else {
            self.log
                .warn(format!("finish of unknown goal {}", goal_label(&id)));
            return;
        };
        if is_terminal(g.status) {
            return;
        }
        g.status = status;
        g.result = Some(result.clone());
        g.ended = Some(Instant::now());
        for req in self.waiting.remove(&id).unwrap_or_default() {
            self.send_result(req, status, result.clone());
        }
        self.publish_status();
    }

    fn cancel(
        &mut self,
        req: RmwRequestId,
        raw: &ros2_client::action::CancelGoalRequest,
    ) -> Option<Vec<GoalId>> {
        let decoded = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(raw)
            .ok()
            .and_then(|b| {
                cdr_encoding::from_bytes::<CancelRequest, byteorder::LittleEndian>(&b).ok()
            });
        let Some((CancelRequest { goal_info }, _)) = decoded else {
            self.log.warn("undecodable cancel request");
            return None;
        };
        let zero_id = goal_info.goal_id == GoalId::ZERO;
        let zero_stamp = goal_info.stamp == Time::ZERO;
        let selected: Vec<GoalId> = self
            .goals
            .iter()
            .filter(|(id, g)| {
                (zero_id && zero_stamp)
                    || (!zero_id && **id == goal_info.goal_id)
                    || (!zero_stamp && g.stamp <= goal_info.stamp)
            })
            .map(|(id, _)| *id)
            .collect();
        let cancelable: Vec<GoalId> = selected
            .iter()
            .copied()
            .filter(|id| {
                matches!(
                    self.goals[id].status,
                    GoalStatusEnum::Accepted | GoalStatusEnum::Executing
                )
            })
            .collect();
        let return_code = if !cancelable.is_empty() {
            CancelGoalResponseEnum::None
        } else if !zero_id && !self.goals.contains_key(&goal_info.goal_id) {
            CancelGoalResponseEnum::UnknownGoal
        } else if !selected.is_empty() {
            CancelGoalResponseEnum::GoalTerminated
        } else {
            CancelGoalResponseEnum::Rejected
        };
        let mut canceling = Vec::new();
        for id in &cancelable {
            if let Some(g) = self.goals.get_mut(id) {
                g.status = GoalStatusEnum::Canceling;
                canceling.push(GoalInfo {
                    goal_id: *id,
                    stamp: g.stamp,
                });
            }
        }
        let resp = CancelGoalResponse {
            return_code,
            goals_canceling: canceling,
        };
        if let Err(e) = self.server.send_cancel_response(req, resp) {
            self.log.warn(format!("cancel response failed: {e:?}"));
        }
        if cancelable.is_empty() {
            None
        } else {
            self.publish_status();
            Some(cancelable)
        }
    }

    /// Forget terminal goals older than the result timeout.
    fn expire(&mut self) {
        let timeout = self.result_timeout;
        let before = self.goals.len();
        self.goals
            .retain(|_, g| g.ended.is_none_or(|t| t.elapsed() < timeout));
        if self.goals.len() != before {
            let goals = &self.goals;
            self.waiting.retain(|id, _| goals.contains_key(id));
            self.publish_status();
        }
    }
}
