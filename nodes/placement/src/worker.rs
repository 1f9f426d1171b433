//! The planning worker: one goal at a time on its own thread; feedback, the result with its code,
//! and the run's bag.

use crate::config::Config;
use crate::goal::{check, plain_name, targets, Checked};
use crate::outputs::{Outputs, Plan};
use crate::stop::{result, Stop};
use ros2_client::action::{GoalEndStatus, GoalId};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};
use trocar::cancel::Cancel;
use trocar::capmap::cache::load_or_build;
use trocar::capmap::BuildEvent;
use trocar::placement::evaluate::{evaluate_placement, EvalOptions, IkEvaluator, PortReach};
use trocar::placement::every_port::WarmStart;
use trocar::placement::method::{plan, Method, Placement, Problem, Status};
use trocar::placement::targets::TaskTargets;
use trocar::placement::RobotModel;
use trocar::robot::{resolve_robot, Robot, Side};
use trocar_msgs::{
    action::{PlanPlacementFeedback, PlanPlacementGoal, PlanPlacementResult as R},
    builtin_interfaces::Time,
    geometry_msgs::PoseArray,
    msg::PortTargets,
    std_msgs::Header,
    RosMessage,
};
use trocar_node::action::goal_label;
use trocar_node::bag::{BagQos, BagWriter};
use trocar_node::convert::{point_from_vector, pose_from_iso};
use trocar_node::{Logger, RosNode};

/// Topic names used by the node and its bags.
#[derive(Clone)]
pub(crate) struct Topics {
    pub(crate) action: String,
    pub(crate) feedback: String,
    pub(crate) placements: String,
    pub(crate) tf_static: String,
}

/// A goal for the worker.
pub(crate) struct Job {
    pub(crate) id: GoalId,
    pub(crate) goal: PlanPlacementGoal,
    pub(crate) cancel: Cancel,
}

pub(crate) enum FromWorker {
    Feedback(GoalId, PlanPlacementFeedback),
    Done(GoalId, GoalEndStatus, Box<R>, Option<Box<Outputs>>),
    Idle,
}

pub(crate) struct Worker {
    pub(crate) cfg: Config,
    pub(crate) topics: Topics,
    pub(crate) log: Logger,
    pub(crate) models: BTreeMap<String, Arc<RobotModel>>,
    pub(crate) tx: mpsc::Sender<FromWorker>,
    pub(crate) context: ros2_client::Context,
    /// The last successful every-port plan: (procedure, robots) and its warm start.
    pub(crate) last_plan: Option<(String, Vec<String>, Arc<WarmStart>)>,
}

/// A progress reporter for one run: feedback to the host, recorded in the bag.
struct Progress<'a> {
    id: GoalId,
    tx: &'a mpsc::Sender<FromWorker>,
    bag: &'a RefCell<Option<BagWriter>>,
    topic: &'a str,
    cancel: &'a Cancel,
    best: RefCell<f64>,
    log: &'a Logger,
}

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

fn record<M: RosMessage + serde::Serialize>(
    bag: &RefCell<Option<BagWriter>>,
    log: &Logger,
    topic: &str,
    qos: BagQos,
    msg: &M,
) {
    let mut b = bag.borrow_mut();
    if let Some(w) = b.as_mut() {
        let r = w
            .add_topic_typed(topic, M::TYPE_NAME, qos)
            .and_then(|_| w.write(topic, now_ns(), msg));
        if let Err(e) = r {
            log.warn(format!(
                "recording {topic}: {e}; recording stopped for this run"
            ));
            *b = None;
        }
    }
}

impl Progress<'_> {
    /// Feedback; `Err(Canceled)` when the client canceled.
    fn report(&self, phase: &str, progress: f32, best: Option<f64>) -> Result<(), Stop> {
        self.send(phase, progress, best);
        if self.cancel.is_set() {
            Err(Stop::Canceled(None))
        } else {
            Ok(())
        }
    }

    fn send(&self, phase: &str, progress: f32, best: Option<f64>) {
        if let Some(b) = best {
            *self.best.borrow_mut() = b;
        }
        let fb = PlanPlacementFeedback {
            phase: phase.into(),
            progress: progress.clamp(0.0, 1.0),
            best_score: *self.best.borrow(),
        };
        record(self.bag, self.log, self.topic, BagQos::RELIABLE, &fb);
        let _ = self.tx.send(FromWorker::Feedback(self.id, fb));
    }
}

fn port_targets_msg(p: &trocar::placement::targets::PortTargets, stamp: Time) -> PortTargets {
    PortTargets {
        header: Header::new(stamp, "world"),
        port: p.port as u32,
        tool: p.tool.clone(),
        rcm: point_from_vector(&p.rcm),
        tip_targets: PoseArray {
            header: Header::new(stamp, "world"),
            poses: p
                .targets
                .iter()
                .map(|t| pose_from_iso(&t.world_from_tip))
                .collect(),
        },
    }
}

/// A robot and its map, loaded once per node.
fn model(
    models: &mut BTreeMap<String, Arc<RobotModel>>,
    cfg: &Config,
    (i, name): (usize, &str),
    pr: &Progress,
    frac: f32,
) -> Result<Arc<RobotModel>, Stop> {
    if let Some(m) = models.get(name) {
        return Ok(m.clone());
    }
    plain_name(&format!("robots[{i}]"), name)?;
    let path = resolve_robot(name).map_err(|e| Stop::bad(format!("robots[{i}]: {e}")))?;
    let robot = Robot::load(&path).map_err(|e| Stop::internal(format!("robot '{name}': {e}")))?;
    pr.report(&format!("loading {name}"), frac, None)?;
    let (map, _) = load_or_build(
        &cfg.cache,
        &robot,
        Side::Left,
        &cfg.build,
        &|_: BuildEvent| {},
    )
    .map_err(|e| Stop::internal(format!("capability map of '{name}': {e}")))?;
    let m = RobotModel::new(Arc::new(robot), Arc::new(map))
        .map_err(|e| Stop::internal(format!("robot '{name}': {e}")))?;
    let m = Arc::new(m);
    models.insert(name.to_string(), m.clone());
    Ok(m)
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Each goal robot with its map, loaded once per node.
fn load_models(
    models: &mut BTreeMap<String, Arc<RobotModel>>,
    cfg: &Config,
    g: &PlanPlacementGoal,
    pr: &Progress,
) -> Result<Vec<Arc<RobotModel>>, Stop> {
    let mut out = Vec::new();
    for (i, r) in g.robots.iter().enumerate() {
        let frac = 0.2 * i as f32 / g.robots.len() as f32;
        out.push(model(models, cfg, (i, r), pr, frac)?);
    }
    Ok(out)
}

/// The success message (for people).
fn summary(c: &Checked, placement: &Placement, reach: &[PortReach], elapsed: f64) -> String {
    let ports: Vec<String> = reach
        .iter()
        .map(|r| format!("port {} {} {:.1} %", r.port, r.arm, 100.0 * r.rate))
        .collect();
    format!(
        "{} with {} for {}: table {:.3} m; IK-verified reach {}; library {:.3} s",
        c.procedure.name,
        c.method,
        c.names.join(", "),
        placement.table_height,
        ports.join(", "),
        elapsed,
    )
}

impl Worker {
    /// The warm start of a goal: the last successful every-port plan, when this goal asks for the
    /// same procedure and robots with the every-port method (its ports may differ).
    fn warm_start_for(&self, checked: &Checked, g: &PlanPlacementGoal) -> Option<Arc<WarmStart>> {
        let (procedure, robots, warm) = self.last_plan.as_ref()?;
        (checked.method == Method::EveryPort
            && *procedure == checked.procedure.name
            && *robots == g.robots)
            .then(|| warm.clone())
    }

    /// Feedback is volatile: give the client's feedback reader a moment to be matched.
    fn wait_for_feedback_reader(&self, cancel: &Cancel) {
        let deadline = Instant::now() + self.cfg.feedback_wait;
        while RosNode::subscriber_count(&self.context, &self.topics.feedback) == 0
            && Instant::now() < deadline
            && !cancel.is_set()
        {
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn record_inputs(&self, bag: &RefCell<Option<BagWriter>>, eval: &TaskTargets) {
        let stamp = Time::now();
        for p in &eval.ports {
            let topic = format!("{}/inputs/port_{}", self.topics.action, p.port);
            let msg = port_targets_msg(p, stamp);
            record(bag, &self.log, &topic, BagQos::RELIABLE, &msg);
        }
    }

    fn run(&mut self, job: &Job, bag: &RefCell<Option<BagWriter>>) -> Result<(R, Outputs), Stop> {
        let g = &job.goal;
        let feedback_topic = format!("{}/feedback", self.topics.action);
        let pr = Progress {
            id: job.id,
            tx: &self.tx,
            bag,
            topic: &feedback_topic,
            cancel: &job.cancel,
            best: RefCell::new(0.0),
            log: &self.log,
        };
        self.wait_for_feedback_reader(&job.cancel);
        pr.report("loading", 0.0, None)?;
        let checked = check(g, &self.cfg)?;
        let t_lib = Instant::now();
        let models = load_models(&mut self.models, &self.cfg, g, &pr)?;
        pr.report("sampling", 0.2, None)?;
        let mut opts = self.cfg.plan.clone();
        (opts.method, opts.cancel) = (checked.method, job.cancel.clone());
        opts.warm_start = self.warm_start_for(&checked, g);
        let (opt, eval) = targets(g, &checked, opts.optimization_samples)?;
        self.record_inputs(bag, &eval);
        pr.report("optimising", 0.3, None)?;
        let robots: Vec<&RobotModel> = models.iter().map(std::convert::AsRef::as_ref).collect();
        let problem = Problem::new(&checked.procedure, robots.clone(), &opt)
            .map_err(|e| Stop::bad(format!("robots: {e}")))?;
        let placement = match plan(&problem, &opts) {
            Ok(p) => p,
            Err(_) if job.cancel.is_set() => return Err(Stop::Canceled(None)),
            Err(e) => return Err(Stop::of_plan(e)),
        };
        let base = Plan {
            placement: &placement,
            robots: &robots,
            procedure: &checked.procedure,
            eval: &eval,
            reach: &[],
            solve: false,
        };
        // The partial best: the plan found, with the ports verified before the cancel.
        let partial = |reach: &[PortReach]| {
            let p = Plan { reach, ..base };
            let out = placement.feasible().then(|| p.outputs().ok()).flatten();
            Stop::Canceled(out.map(Box::new))
        };
        if job.cancel.is_set() {
            return Err(partial(&[]));
        }
        if let Status::Infeasible { reason } = &placement.status {
            let method = checked.method;
            return Err(Stop::infeasible(format!(
                "no feasible placement ({method}): {reason}"
            )));
        }
        let coverage: Vec<f64> = placement
            .humanoids
            .iter()
            .flat_map(|h| h.map_coverage.iter().flatten().copied())
            .collect();
        pr.send("verifying", 0.6, Some(mean(&coverage)));
        let reach = self
            .verify(&pr, &placement, &robots, &eval, g.seed, &checked)
            .map_err(|done| partial(&done))?;
        let out = Plan {
            reach: &reach,
            solve: true,
            ..base
        }
        .outputs()
        .map_err(Stop::internal)?;
        let elapsed = t_lib.elapsed().as_secs_f64();
        let mut r = result(R::SUCCESS, summary(&checked, &placement, &reach, elapsed));
        (r.placements, r.table, r.elapsed_s) = (out.placements.clone(), out.table.clone(), elapsed);
        r.warm_start = placement.warm_start;
        if checked.method == Method::EveryPort {
            self.last_plan = WarmStart::from_placement(&placement).map(|w| {
                (
                    checked.procedure.name.clone(),
                    g.robots.clone(),
                    Arc::new(w),
                )
            });
        }
        Ok((r, out))
    }

    /// IK-verified reach per port; on cancel, `Err` with the ports verified before it.
    fn verify(
        &self,
        pr: &Progress,
        placement: &Placement,
        robots: &[&RobotModel],
        eval: &TaskTargets,
        seed: u64,
        checked: &Checked,
    ) -> Result<Vec<PortReach>, Vec<PortReach>> {
        let eo = EvalOptions {
            samples: checked.n,
            cancel: pr.cancel.clone(),
            ..EvalOptions::default()
        };
        let ev = IkEvaluator::new(eo, seed).with_tools(checked.procedure.tools.clone());
        let ports = eval.ports.len().max(1);
        evaluate_placement(&ev, placement, robots, eval, |done| {
            if pr.cancel.is_set() {
                // The last port may have been cut short.
                return Err(done[..done.len() - 1].to_vec());
            }
            let rates: Vec<f64> = done.iter().map(|r| r.rate).collect();
            let progress = 0.6 + 0.4 * done.len() as f32 / ports as f32;
            pr.send("verifying", progress, Some(mean(&rates)));
            Ok(())
        })
    }

    /// Run one job: feedback, the result to the host, and the bag.
    pub(crate) fn serve(&mut self, job: Job) {
        let label = goal_label(&job.id);
        let bag = RefCell::new(None);
        let mut bag_note = String::new();
        if self.cfg.record {
            let dir = self
                .cfg
                .bag_dir
                .join(format!("placement_{}_{label}", chrono_like_stamp()));
            match BagWriter::create(&dir) {
                Ok(w) => {
                    bag_note = format!("; recorded to {}", dir.display());
                    *bag.borrow_mut() = Some(w);
                }
                Err(e) => self.log.warn(format!("goal {label}: not recorded: {e}")),
            }
        }
        let goal_topic = format!("{}/goal", self.topics.action);
        record(&bag, &self.log, &goal_topic, BagQos::RELIABLE, &job.goal);
        let (status, mut result, outputs) = match self.run(&job, &bag) {
            Ok((r, o)) => (GoalEndStatus::Succeeded, r, Some(o)),
            Err(Stop::Canceled(partial)) => {
                let mut r = result(R::CANCELED, "canceled by the client");
                if let Some(p) = &partial {
                    r.message
                        .push_str("; placements hold the best plan found before the cancel");
                    r.placements = p.placements.clone();
                    r.table = p.table.clone();
                }
                (GoalEndStatus::Canceled, r, None)
            }
            Err(Stop::Ended { code, message }) => {
                (GoalEndStatus::Aborted, result(code, message), None)
            }
        };
        if bag.borrow().is_some() {
            result.message.push_str(&bag_note);
        }
        self.finish_bag(&bag, &label, &result, outputs.as_ref());
        match status {
            GoalEndStatus::Succeeded => self.log.info(format!("goal {label}: {}", result.message)),
            _ => self
                .log
                .warn(format!("goal {label} {status:?}: {}", result.message)),
        }
        let done = FromWorker::Done(job.id, status, Box::new(result), outputs.map(Box::new));
        let _ = self.tx.send(done);
    }

    fn finish_bag(
        &self,
        bag: &RefCell<Option<BagWriter>>,
        label: &str,
        result: &R,
        outputs: Option<&Outputs>,
    ) {
        let result_topic = format!("{}/result", self.topics.action);
        record(bag, &self.log, &result_topic, BagQos::RELIABLE, result);
        if let Some(o) = outputs {
            for p in &o.placements {
                let topic = format!("{}/{}", self.topics.placements, p.name);
                record(bag, &self.log, &topic, BagQos::LATCHED, p);
            }
            record(
                bag,
                &self.log,
                &self.topics.tf_static,
                BagQos::LATCHED,
                &o.tf,
            );
        }
        if let Some(w) = bag.borrow_mut().take() {
            if let Err(e) = w.finish() {
                self.log
                    .warn(format!("goal {label}: bag not finished: {e}"));
            }
        }
    }
}

/// `YYYYmmdd_HHMMSS` (UTC) without a date library.
fn chrono_like_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil-from-days (Howard Hinnant).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}_{:02}{:02}{:02}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}
