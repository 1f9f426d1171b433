//! `placement`: the action `~/plan_placement` (`trocar_msgs/PlanPlacement`) over `trocar::placement`.
//!
//! A goal names a procedure (its table, patient, room and ports), one robot per humanoid, the method
//! (`every-port`, `exact`, `base-mount`, `base`, `heuristic`; empty: parameter `method`), the IK-verified
//! targets per port (`n_targets`; 0: parameter `eval.samples`) and a seed. `ports` refine the
//! procedure's ports by id ([`goal`]): tip targets, and the humanoid and arm holding each; an empty
//! `humanoid` or `arm` leaves the slot to the planner (every-port only; other methods refuse).
//!
//! Phases (feedback `phase`, `progress` of the whole run, `best_score`): `loading` (robots and their
//! capability maps, built and cached when missing), `sampling` (tool-tip targets), `optimising` (the
//! method; `best_score` = mean map coverage of the plan found), `verifying` (IK per port;
//! `best_score` = mean verified reach so far). The result carries a `code` (SUCCESS, BUSY, BAD_GOAL,
//! INFEASIBLE, CANCELED, INTERNAL_ERROR), per humanoid the base pose in `world`, both arms' end
//! effectors and tool mounts and per port the RCM and the predicted and IK-verified reach.
//!
//! Work runs on a worker thread, one goal at a time: a goal arriving while another runs is accepted
//! and aborted at once with code BUSY; a goal whose id was already seen is rejected. A cancel sets
//! the planner's cancel token; the worker stops at its next check (inside the optimisation and the
//! IK loops) and the goal ends CANCELED with the best plan found so far. Results are kept for late
//! clients (`result_timeout_s`); a client that disappears mid-goal costs nothing.
//!
//! Every successful plan is latched on `~/placements/<humanoid>` (`trocar_msgs/HumanoidPlacement`),
//! `<humanoid>/base_pose` (`geometry_msgs/PoseStamped` in `world`), `/tf_static` (the tree of
//! [`outputs`]), and for RViz `<humanoid>/robot_description` and `<humanoid>/joint_states`
//! ([`description`](trocar_placement_node::description)) and `~/scene` ([`scene`](trocar_placement_node::scene)). Every run is recorded as a rosbag2 bag (MCAP) under `bag_dir`: the goal, the
//! targets used (`PortTargets` per port), the feedback, the result, the placements and the transforms.

mod worker;

// The goal checks and outputs are the library (so they can be tested and fuzzed without DDS).
use trocar_placement_node::{config, goal, outputs, stop};

use ros2_client::action::{ActionServerQosPolicies, GoalEndStatus, GoalId};
use std::collections::BTreeMap;
use std::sync::mpsc;
use std::time::{Duration, Instant};
use trocar::cancel::Cancel;
use trocar_msgs::{
    action::{PlanPlacement, PlanPlacementResult as R},
    geometry_msgs::{PoseStamped, TransformStamped},
    msg::HumanoidPlacement,
    qos,
    sensor_msgs::JointState,
    std_msgs::StringMsg,
    tf2_msgs::TFMessage,
    visualization_msgs::MarkerArray,
    NodeExt,
};
use trocar_node::action::{goal_label, ActionEvent, ActionHost};
use trocar_node::runtime::BoxError;
use trocar_node::RosNode;
use worker::{FromWorker, Job, Topics, Worker};

const NODE: &str = "placement";

/// A canceled goal whose worker has not stopped by then ends CANCELED anyway (the node stays busy
/// until the worker is idle), e.g. while a capability map is being built.
const CANCEL_GRACE: Duration = Duration::from_secs(1);

fn main() {
    trocar_node::runtime::main_with(NODE, run);
}

/// The goal on the worker: its id, cancel token, when it was canceled, whether it has ended.
struct Running {
    id: GoalId,
    cancel: Cancel,
    canceled_at: Option<Instant>,
    ended: bool,
}

/// The latched topics of one humanoid.
struct HumanoidTopics {
    placement: ros2_client::Publisher<HumanoidPlacement>,
    base_pose: ros2_client::Publisher<PoseStamped>,
    description: ros2_client::Publisher<StringMsg>,
    joint_states: ros2_client::Publisher<JointState>,
}

impl HumanoidTopics {
    fn new(ros: &mut RosNode, topics: &Topics, h: &str) -> Result<HumanoidTopics, BoxError> {
        let latched = qos::latched(1);
        let placements = ros.name(&format!("{}/{h}", topics.placements))?;
        let base_pose = ros.name(&format!("{h}/base_pose"))?;
        let description = ros.name(&format!("{h}/robot_description"))?;
        let joint_states = ros.name(&format!("{h}/joint_states"))?;
        let node = &mut ros.node;
        Ok(HumanoidTopics {
            placement: node.ros_publisher(&placements, &latched)?,
            base_pose: node.ros_publisher(&base_pose, &latched)?,
            description: node.ros_publisher(&description, &latched)?,
            joint_states: node.ros_publisher(&joint_states, &latched)?,
        })
    }
}

/// The latched outputs of every plan so far.
struct Latched {
    humanoids: BTreeMap<String, HumanoidTopics>,
    scene: ros2_client::Publisher<MarkerArray>,
    tf_pub: ros2_client::Publisher<TFMessage>,
    /// Every frame placed so far, by child frame (a plan replaces its humanoids' frames, the table
    /// and all ports).
    tf_frames: BTreeMap<String, TransformStamped>,
}

impl Latched {
    fn new(ros: &mut RosNode) -> Result<Latched, BoxError> {
        let name = ros.name("/tf_static")?;
        let scene = ros.name("~/scene")?;
        Ok(Latched {
            humanoids: BTreeMap::new(),
            scene: ros.node.ros_publisher(&scene, &qos::latched(1))?,
            tf_pub: ros
                .node
                .ros_publisher::<TFMessage>(&name, &qos::latched(1))?,
            tf_frames: BTreeMap::new(),
        })
    }

    fn publish(
        &mut self,
        ros: &mut RosNode,
        topics: &Topics,
        o: outputs::Outputs,
    ) -> Result<(), BoxError> {
        let log = ros.log.clone();
        let warn = |what: &str, r: Result<(), String>| {
            if let Err(e) = r {
                log.warn(format!("{what} publish failed: {e}"));
            }
        };
        for (p, view) in o.placements.iter().zip(o.views) {
            if !self.humanoids.contains_key(&p.name) {
                let t = HumanoidTopics::new(ros, topics, &p.name)?;
                self.humanoids.insert(p.name.clone(), t);
            }
            let t = &self.humanoids[&p.name];
            warn(
                "placement",
                t.placement.publish(p.clone()).map_err(|e| format!("{e:?}")),
            );
            warn(
                "base pose",
                t.base_pose
                    .publish(p.base.clone())
                    .map_err(|e| format!("{e:?}")),
            );
            warn(
                "robot_description",
                t.description
                    .publish(view.description)
                    .map_err(|e| format!("{e:?}")),
            );
            warn(
                "joint_states",
                t.joint_states
                    .publish(view.joint_states)
                    .map_err(|e| format!("{e:?}")),
            );
        }
        warn(
            "scene",
            self.scene.publish(o.scene).map_err(|e| format!("{e:?}")),
        );
        self.tf_frames
            .retain(|k, _| k != "table" && !k.starts_with("port_"));
        for t in o.tf.transforms {
            self.tf_frames.insert(t.child_frame_id.clone(), t);
        }
        let all = TFMessage {
            transforms: self.tf_frames.values().cloned().collect(),
        };
        if let Err(e) = self.tf_pub.publish(all) {
            log.warn(format!("/tf_static publish failed: {e:?}"));
        }
        Ok(())
    }
}

type Host = ActionHost<
    trocar_msgs::action::PlanPlacementGoal,
    R,
    trocar_msgs::action::PlanPlacementFeedback,
>;

/// The action side of the node: the host, the goal on the worker, the queue to it.
struct Server {
    host: Host,
    running: Option<Running>,
    job_tx: mpsc::Sender<Job>,
    log: trocar_node::Logger,
}

impl Server {
    fn new_goal(&mut self, id: GoalId, goal: trocar_msgs::action::PlanPlacementGoal) {
        let label = goal_label(&id);
        if let Some(busy) = &self.running {
            let msg = format!(
                "busy: goal {} is running; this node plans one goal at a time (retry when it ends, or cancel it)",
                goal_label(&busy.id)
            );
            self.log.warn(format!("goal {label} aborted: {msg}"));
            let r = stop::result(R::BUSY, msg);
            self.host.finish(id, GoalEndStatus::Aborted, r);
            return;
        }
        self.log.info(format!(
            "goal {label}: procedure '{}', robots [{}], method '{}', n_targets {}, seed {}, {} explicit ports",
            goal.procedure, goal.robots.join(", "), goal.method, goal.n_targets, goal.seed, goal.ports.len()
        ));
        let cancel = Cancel::new();
        self.running = Some(Running {
            id,
            cancel: cancel.clone(),
            canceled_at: None,
            ended: false,
        });
        if self.job_tx.send(Job { id, goal, cancel }).is_err() {
            let r = stop::result(R::INTERNAL_ERROR, "the worker thread is gone");
            self.host.finish(id, GoalEndStatus::Aborted, r);
        }
    }

    /// The running goal's token is set (it ends when the worker stops); others end at once.
    fn cancel(&mut self, id: GoalId) {
        self.log
            .info(format!("goal {}: cancel requested", goal_label(&id)));
        match self.running.as_mut().filter(|r| r.id == id) {
            Some(r) => {
                r.cancel.set();
                r.canceled_at.get_or_insert_with(Instant::now);
            }
            None => {
                let r = stop::result(R::CANCELED, "canceled by the client");
                self.host.finish(id, GoalEndStatus::Canceled, r);
            }
        }
    }

    fn on_worker(
        &mut self,
        msg: FromWorker,
        latched: &mut Latched,
        ros: &mut RosNode,
        topics: &Topics,
    ) -> Result<(), BoxError> {
        match msg {
            FromWorker::Feedback(id, fb) => {
                if self.host.status(&id) == Some(ros2_client::action::GoalStatusEnum::Executing) {
                    self.host.feedback(id, fb);
                }
            }
            FromWorker::Done(id, status, result, outputs) => {
                if let Some(o) = outputs {
                    latched.publish(ros, topics, *o)?;
                }
                self.host.finish(id, status, *result);
            }
            FromWorker::Idle => self.running = None,
        }
        Ok(())
    }

    /// A canceled goal whose worker is slow to stop ends after [`CANCEL_GRACE`].
    fn cancel_overdue(&mut self) {
        if let Some(r) = self.running.as_mut() {
            if !r.ended && r.canceled_at.is_some_and(|t| t.elapsed() > CANCEL_GRACE) {
                r.ended = true;
                let msg = "canceled by the client; the worker is still stopping (no partial plan)";
                let result = stop::result(R::CANCELED, msg);
                self.host.finish(r.id, GoalEndStatus::Canceled, result);
            }
        }
    }
}

fn topics(ros: &RosNode) -> Result<Topics, BoxError> {
    let action = ros.names.resolve("~/plan_placement")?;
    Ok(Topics {
        feedback: format!("{action}/_action/feedback"),
        action,
        placements: ros.names.resolve("~/placements")?,
        tf_static: ros.names.resolve("/tf_static")?,
    })
}

fn spawn_worker(
    worker: Worker,
    job_rx: mpsc::Receiver<Job>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    let mut worker = worker;
    std::thread::Builder::new()
        .name("placement-worker".into())
        .spawn(move || {
            while let Ok(job) = job_rx.recv() {
                worker.serve(job);
                let _ = worker.tx.send(FromWorker::Idle);
            }
        })
}

fn run() -> Result<(), BoxError> {
    let mut ros = RosNode::start(NODE, &config::specs())?;
    let (cfg, result_timeout) = config::config(&ros.params)?;
    let log = ros.log.clone();
    let topics = topics(&ros)?;
    let action_server = ros.node.ros_action_server::<PlanPlacement>(
        &ros.name("~/plan_placement")?,
        ActionServerQosPolicies {
            goal_service: qos::services(),
            result_service: qos::services(),
            cancel_service: qos::services(),
            feedback_publisher: qos::reliable(),
            status_publisher: qos::latched(1),
        },
    )?;
    let mut latched = Latched::new(&mut ros)?;
    let (tx, rx) = mpsc::channel::<FromWorker>();
    let (job_tx, job_rx) = mpsc::channel::<Job>();
    let worker = Worker {
        cfg,
        topics: topics.clone(),
        log: log.clone(),
        models: BTreeMap::new(),
        tx,
        context: ros.context.clone(),
        last_plan: None,
    };
    let worker_thread = spawn_worker(worker, job_rx)?;
    let mut server = Server {
        host: ActionHost::new(action_server, result_timeout, log.clone()),
        running: None,
        job_tx,
        log: log.clone(),
    };
    log.info(format!(
        "{} up (domain {}): action {}, placements on {}/<humanoid>, <humanoid>/base_pose, frames on {}",
        ros.names.fully_qualified(),
        ros.domain_id,
        topics.action,
        topics.placements,
        topics.tf_static
    ));
    while !ros.shutdown.is_set() {
        for ev in server.host.poll() {
            match ev {
                ActionEvent::NewGoal { req, id, goal } => {
                    server.host.accept(req, id);
                    server.new_goal(id, goal);
                }
                ActionEvent::Cancel(ids) => ids.into_iter().for_each(|id| server.cancel(id)),
            }
        }
        server.cancel_overdue();
        while let Ok(msg) = rx.try_recv() {
            server.on_worker(msg, &mut latched, &mut ros, &topics)?;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    log.info("shutting down");
    if let Some(r) = &server.running {
        r.cancel.set();
    }
    // The worker holds a clone of the context: let it end (a canceled goal stops at its next check)
    // so the context is dropped and the node announces that it left the graph.
    drop(server);
    if !trocar_node::join_within(worker_thread, Duration::from_secs(5)) {
        log.warn("the planning worker did not stop within 5 s: leaving without announcing it");
    }
    drop(latched);
    ros.stop();
    Ok(())
}
