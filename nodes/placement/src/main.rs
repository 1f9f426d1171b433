//! `placement`: the action `~/plan_placement` (`trocar_msgs/PlanPlacement`) over `trocar::placement`.
//!
//! A goal names a procedure (its table, patient, room and ports), one robot per humanoid, the method
//! (`every-port`, `exact`, `base-mount`, `base`, `heuristic`; empty: parameter `method`), the IK-verified targets per
//! port (`n_targets`; 0: parameter `eval.samples`) and a seed. `ports` may refine the procedure's ports:
//! a `PortSpec` with `tip_targets` replaces that port's sampled targets (world frame, at the procedure's
//! default table height; `rcm` is the port's RCM for them); its `tool`, `humanoid` (`<robot>_<index>`)
//! and `arm`, when given, must agree with the procedure.
//!
//! Phases (feedback `phase`, `progress` of the whole run, `best_score`): `loading` (robots and their
//! capability maps, built and cached when missing), `sampling` (tool-tip targets), `optimising` (the
//! method; `best_score` = mean map coverage of the optimisation targets), `verifying` (IK per port;
//! `best_score` = mean verified reach so far). The result holds per humanoid the base pose in `world`,
//! both tool mounts and per port the predicted and IK-verified reach; `elapsed_s` is the library time.
//!
//! Work runs on a worker thread, one goal at a time: a goal arriving while another runs is accepted and
//! aborted at once with the reason; a goal whose id was already seen is rejected; cancelling ends the
//! goal at once (the worker stops at its next checkpoint: between phases and between ports). Results are
//! kept for late clients (`result_timeout_s`); a client that disappears mid-goal costs nothing.
//!
//! Every successful plan is latched on `~/placements/<humanoid>` (`trocar_msgs/HumanoidPlacement`) and
//! broadcast on `/tf_static`: `world` → `<humanoid>/pelvis` (the base) → `<humanoid>/<arm>_tool_base`
//! (the tool base with the planned mount, the arm at an IK solution for its port's central targets, or
//! at its nominal configuration when it holds no port). Every run is recorded as
//! a rosbag2 bag (MCAP) under `bag_dir`: the goal, the targets used (`PortTargets` per port), the
//! feedback, the result, the placements and the transforms.

use nalgebra::Isometry3;
use ros2_client::action::{ActionServerQosPolicies, GoalEndStatus, GoalId};
use ros2_client::ParameterValue as V;
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};
use trocar::capmap::cache::load_or_build;
use trocar::capmap::{BuildEvent, BuildOptions};
use trocar::kinematics::{fk, ArmScratch};
use trocar::placement::evaluate::{evaluate_placement, EvalOptions, IkEvaluator};
use trocar::placement::exact::representative_configuration;
use trocar::placement::method::{check_robots, plan, Method, PlanOptions, Problem, Status};
use trocar::placement::targets::{
    ConeTargets, Target, TargetGenerator, TaskTargets, OPTIMIZATION_SALT,
};
use trocar::placement::RobotModel;
use trocar::robot::{resolve_robot, Robot, Side};
use trocar::task::procedure::{list_procedures, Procedure};
use trocar::task::rcm::{rcm_candidates, RcmOptions};
use trocar_msgs::{
    action::{PlanPlacement, PlanPlacementFeedback, PlanPlacementGoal, PlanPlacementResult},
    builtin_interfaces::Time,
    geometry_msgs::{PoseArray, PoseStamped, TransformStamped},
    msg::{HumanoidPlacement, PortReach, PortSpec, PortTargets},
    qos,
    std_msgs::Header,
    tf2_msgs::TFMessage,
    NodeExt, RosMessage,
};
use trocar_node::action::{goal_label, ActionEvent, ActionHost};
use trocar_node::bag::{BagQos, BagWriter};
use trocar_node::convert::{
    iso_from_pose, point_from_vector, pose_from_iso, transform_from_iso, vector_from_point,
};
use trocar_node::map_params;
use trocar_node::params::ParamSpec;
use trocar_node::runtime::BoxError;
use trocar_node::{Logger, RosNode};

const NODE: &str = "placement";

fn specs() -> Vec<ParamSpec> {
    let mut specs = vec![
        ParamSpec::new(
            "method",
            V::String("every-port".into()),
            "method when a goal gives none: every-port, exact, base-mount, base, heuristic",
        ),
        ParamSpec::new(
            "eval.samples",
            V::Integer(1000),
            "IK-verified tip targets per port when a goal's n_targets is 0",
        ),
        ParamSpec::new(
            "max_targets",
            V::Integer(20_000),
            "largest n_targets (or explicit tip targets) per port a goal may ask for",
        ),
        ParamSpec::new(
            "plan.options_file",
            V::String(String::new()),
            "placement options YAML (trocar::placement::method::PlanOptions); empty: defaults",
        ),
        ParamSpec::new(
            "record",
            V::Boolean(true),
            "record every run as a rosbag2 bag",
        ),
        ParamSpec::new(
            "bag_dir",
            V::String("trocar_bags".into()),
            "directory of the run bags (relative: to the working directory)",
        ),
        ParamSpec::new(
            "result_timeout_s",
            V::Double(900.0),
            "how long finished goals' results are kept for clients",
        ),
        ParamSpec::new(
            "feedback_wait_s",
            V::Double(1.0),
            "wait up to this for the client's feedback subscription before starting",
        ),
    ];
    specs.extend(map_params::specs(1 << 28));
    specs
}

struct Config {
    method: Method,
    eval_samples: usize,
    max_targets: usize,
    plan: PlanOptions,
    build: BuildOptions,
    cache: PathBuf,
    record: bool,
    bag_dir: PathBuf,
    feedback_wait: Duration,
}

fn config(n: &RosNode) -> Result<(Config, Duration), BoxError> {
    let p = &n.params;
    let method: Method = p.string("method").parse()?;
    let plan = match p.string("plan.options_file") {
        f if f.is_empty() => PlanOptions::default(),
        f => PlanOptions::from_yaml(
            &std::fs::read_to_string(&f).map_err(|e| format!("plan.options_file {f}: {e}"))?,
        )
        .map_err(|e| format!("plan.options_file {f}: {e}"))?,
    };
    let (build, cache) = map_params::read(p)?;
    let timeout = p.f64("result_timeout_s");
    let wait = p.f64("feedback_wait_s");
    if !(timeout.is_finite() && timeout > 0.0 && wait.is_finite() && wait >= 0.0) {
        return Err("result_timeout_s must be > 0 and feedback_wait_s >= 0".into());
    }
    let eval_samples = p.u64("eval.samples")? as usize;
    if eval_samples == 0 {
        return Err("eval.samples must be > 0".into());
    }
    Ok((
        Config {
            method,
            eval_samples,
            max_targets: p.u64("max_targets")? as usize,
            plan,
            build,
            cache,
            record: p.bool("record"),
            bag_dir: PathBuf::from(p.string("bag_dir")),
            feedback_wait: Duration::from_secs_f64(wait),
        },
        Duration::from_secs_f64(timeout),
    ))
}

/// Topic names used by the node and its bags.
#[derive(Clone)]
struct Topics {
    action: String,
    feedback: String,
    placements: String,
    tf_static: String,
}

/// A goal for the worker.
struct Job {
    id: GoalId,
    goal: PlanPlacementGoal,
    cancel: Arc<AtomicBool>,
}

/// What a successful run publishes.
struct Outputs {
    placements: Vec<HumanoidPlacement>,
    tf: TFMessage,
}

enum FromWorker {
    Feedback(GoalId, PlanPlacementFeedback),
    Done(GoalId, GoalEndStatus, PlanPlacementResult, Option<Outputs>),
    Idle,
}

enum Stop {
    Canceled,
    Failed(String),
}

impl<E: std::fmt::Display> From<E> for Stop {
    fn from(e: E) -> Stop {
        Stop::Failed(e.to_string())
    }
}

struct Worker {
    cfg: Config,
    topics: Topics,
    log: Logger,
    models: BTreeMap<String, Arc<RobotModel>>,
    tx: mpsc::Sender<FromWorker>,
    context: ros2_client::Context,
}

/// A progress reporter for one run: feedback to the host, recorded in the bag.
struct Progress<'a> {
    id: GoalId,
    tx: &'a mpsc::Sender<FromWorker>,
    bag: &'a RefCell<Option<BagWriter>>,
    topic: &'a str,
    cancel: &'a AtomicBool,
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
    fn report(&self, phase: &str, progress: f32, best: Option<f64>) -> Result<(), Stop> {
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
        self.check()
    }

    fn check(&self) -> Result<(), Stop> {
        if self.cancel.load(Ordering::SeqCst) {
            Err(Stop::Canceled)
        } else {
            Ok(())
        }
    }
}

/// Only names: a goal must not make the node read arbitrary files.
fn plain_name(what: &str, s: &str) -> Result<(), Stop> {
    if s.is_empty() || s.contains('/') || s.contains('\\') || s.contains("..") {
        Err(Stop::Failed(format!("{what} '{s}' is not a name")))
    } else {
        Ok(())
    }
}

fn humanoid_name(robot: &str, h: usize) -> String {
    format!("{robot}_{h}")
}

/// Replace sampled targets by a goal's explicit ones (see the module docs).
fn apply_port_specs(
    specs: &[PortSpec],
    procedure: &Procedure,
    names: &[String],
    opt: &mut TaskTargets,
    eval: &mut TaskTargets,
    opt_n: usize,
    max_targets: usize,
) -> Result<(), Stop> {
    let mut seen = Vec::new();
    for s in specs {
        let id = s.id as usize;
        if seen.contains(&id) {
            return Err(Stop::Failed(format!("port {id} is given twice in ports")));
        }
        seen.push(id);
        let port = procedure.port(id)?;
        if !s.tool.is_empty() && s.tool != port.tool {
            return Err(Stop::Failed(format!(
                "port {id} uses tool '{}' in procedure '{}', the goal says '{}'",
                port.tool, procedure.name, s.tool
            )));
        }
        let holder = &names[port.humanoid];
        if !s.humanoid.is_empty() && s.humanoid != *holder {
            return Err(Stop::Failed(format!(
                "port {id} is held by humanoid '{holder}' in procedure '{}', the goal says '{}' (reassigning ports is not supported)",
                procedure.name, s.humanoid
            )));
        }
        if !s.arm.is_empty() && s.arm != port.arm.name() {
            return Err(Stop::Failed(format!(
                "port {id} is held by the {} arm in procedure '{}', the goal says '{}'",
                port.arm, procedure.name, s.arm
            )));
        }
        let poses = &s.tip_targets.poses;
        if poses.is_empty() {
            continue;
        }
        if poses.len() > max_targets {
            return Err(Stop::Failed(format!(
                "port {id}: {} tip targets exceed the limit of {max_targets} (parameter max_targets)",
                poses.len()
            )));
        }
        let frame = &s.tip_targets.header.frame_id;
        if !(frame.is_empty() || frame == "world") {
            return Err(Stop::Failed(format!(
                "port {id}: unknown frame '{frame}' of tip_targets (must be 'world')"
            )));
        }
        let rcm = vector_from_point(&s.rcm).map_err(|e| format!("port {id}: rcm: {e}"))?;
        let tool = procedure.tool_of(id)?;
        let mut targets = Vec::with_capacity(poses.len());
        for (i, p) in poses.iter().enumerate() {
            let tip = iso_from_pose(p).map_err(|e| format!("port {id}: tip_targets[{i}]: {e}"))?;
            let world_from_t0 = rcm_candidates(tool, &tip, &rcm, &RcmOptions::default())
                .into_iter()
                .map(|c| c.world_from_t0)
                .collect();
            targets.push(Target {
                world_from_tip: tip,
                world_from_t0,
            });
        }
        for (set, n) in [(&mut *eval, usize::MAX), (&mut *opt, opt_n)] {
            if let Some(pt) = set.ports.iter_mut().find(|p| p.port == id) {
                pt.rcm = rcm;
                pt.targets = targets.iter().take(n).cloned().collect();
            }
        }
    }
    Ok(())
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
    name: &str,
    pr: &Progress,
    frac: f32,
) -> Result<Arc<RobotModel>, Stop> {
    if let Some(m) = models.get(name) {
        return Ok(m.clone());
    }
    plain_name("robot", name)?;
    let robot = Robot::load(&resolve_robot(name)?)?;
    pr.report(&format!("loading {name}"), frac, None)?;
    let (map, _) = load_or_build(
        &cfg.cache,
        &robot,
        Side::Left,
        &cfg.build,
        &|_: BuildEvent| {},
    )?;
    let m = Arc::new(RobotModel::new(Arc::new(robot), Arc::new(map))?);
    models.insert(name.to_string(), m.clone());
    Ok(m)
}

impl Worker {
    fn run(
        &mut self,
        job: &Job,
        bag: &RefCell<Option<BagWriter>>,
    ) -> Result<(PlanPlacementResult, Outputs), Stop> {
        let t_start = Instant::now();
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
        // Feedback is volatile: give the client's feedback reader a moment to be matched.
        let deadline = Instant::now() + self.cfg.feedback_wait;
        while RosNode::subscriber_count(&self.context, &self.topics.feedback) == 0
            && Instant::now() < deadline
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        pr.report("loading", 0.0, None)?;
        if g.procedure.is_empty() {
            return Err(Stop::Failed(format!(
                "procedure is empty: name one of {} (explicit ports refine a procedure's ports; the procedure gives the table, patient and room)",
                list_procedures().join(", ")
            )));
        }
        plain_name("procedure", &g.procedure)?;
        let procedure = Procedure::load_named(&g.procedure)?;
        if g.robots.is_empty() {
            return Err(Stop::Failed(format!(
                "robots is empty: procedure '{}' needs {} robot(s), one per humanoid",
                procedure.name,
                procedure.humanoid_count()
            )));
        }
        check_robots(&procedure, g.robots.len())?;
        let method: Method = if g.method.is_empty() {
            self.cfg.method
        } else {
            g.method.parse()?
        };
        let n = if g.n_targets == 0 {
            self.cfg.eval_samples
        } else {
            g.n_targets as usize
        };
        if n > self.cfg.max_targets {
            return Err(Stop::Failed(format!(
                "n_targets {n} exceeds the limit of {} per port (parameter max_targets)",
                self.cfg.max_targets
            )));
        }
        let mut opts = self.cfg.plan.clone();
        opts.method = method;
        let t_lib = Instant::now();
        let mut models = Vec::new();
        for (i, r) in g.robots.iter().enumerate() {
            models.push(model(
                &mut self.models,
                &self.cfg,
                r,
                &pr,
                0.2 * i as f32 / g.robots.len() as f32,
            )?);
        }
        pr.report("sampling", 0.2, None)?;
        let gen = ConeTargets::default();
        let mut eval = gen.generate(&procedure, n, g.seed)?;
        let mut opt = gen.generate(
            &procedure,
            opts.optimization_samples,
            g.seed ^ OPTIMIZATION_SALT,
        )?;
        let names: Vec<String> = g
            .robots
            .iter()
            .enumerate()
            .map(|(h, r)| humanoid_name(r, h))
            .collect();
        apply_port_specs(
            &g.ports,
            &procedure,
            &names,
            &mut opt,
            &mut eval,
            opts.optimization_samples,
            self.cfg.max_targets,
        )?;
        let stamp = Time::now();
        for p in &eval.ports {
            let topic = format!("{}/inputs/port_{}", self.topics.action, p.port);
            record(
                bag,
                &self.log,
                &topic,
                BagQos::RELIABLE,
                &port_targets_msg(p, stamp),
            );
        }
        pr.report("optimising", 0.3, None)?;
        let robots: Vec<&RobotModel> = models.iter().map(|m| m.as_ref()).collect();
        let problem = Problem::new(&procedure, robots.clone(), &opt)?;
        let placement = plan(&problem, &opts)?;
        if let Status::Infeasible { reason } = &placement.status {
            return Err(Stop::Failed(format!(
                "no feasible placement ({method}): {reason}"
            )));
        }
        let coverage: Vec<f64> = placement
            .humanoids
            .iter()
            .flat_map(|h| h.map_coverage.iter().flatten().copied())
            .collect();
        let mean = |v: &[f64]| {
            if v.is_empty() {
                0.0
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        pr.report("verifying", 0.6, Some(mean(&coverage)))?;
        let eo = EvalOptions {
            samples: n,
            ..EvalOptions::default()
        };
        let ev = IkEvaluator::new(eo, g.seed).with_tools(procedure.tools.clone());
        let ports = eval.ports.len().max(1);
        let reach = evaluate_placement(&ev, &placement, &robots, &eval, |done| {
            let rates: Vec<f64> = done.iter().map(|r| r.rate).collect();
            pr.report(
                "verifying",
                0.6 + 0.4 * done.len() as f32 / ports as f32,
                Some(mean(&rates)),
            )
        })?;
        let elapsed = t_lib.elapsed().as_secs_f64();

        // Messages.
        let stamp = Time::now();
        let mut placements = Vec::new();
        let mut tf = TFMessage::default();
        for (hp, model) in placement.humanoids.iter().zip(&robots) {
            let name = humanoid_name(&hp.robot, hp.humanoid);
            let world_from_base = hp.base.world_from_base();
            let base_frame = format!("{name}/{}", model.robot.config.base_frame);
            tf.transforms.push(TransformStamped {
                header: Header::new(stamp, "world"),
                child_frame_id: base_frame.clone(),
                transform: transform_from_iso(&world_from_base),
            });
            let mount_msg = |side: Side| {
                let m = &hp.mounts[side.index()];
                TransformStamped {
                    header: Header::new(stamp, format!("{name}/{side}_ee")),
                    child_frame_id: format!("{name}/{side}_tool_base"),
                    transform: transform_from_iso(&m.ee_from_t0()),
                }
            };
            for side in Side::BOTH {
                let arm = model.robot.arm(side);
                // The arm at an IK solution for its port's central targets (the configuration the
                // exact method checks for clearance); the nominal pose when it holds no port or no
                // solution is found.
                let mount = &hp.mounts[side.index()];
                let q = match opt.arm_port(hp.humanoid, side) {
                    Some(port) => representative_configuration(
                        model.arm(side),
                        port,
                        &world_from_base,
                        &mount.t0_from_ee(),
                        placement.table_height - opt.h0,
                    ),
                    None => arm.nominal.clone(),
                };
                let base_from_ee: Isometry3<f64> = fk(arm, &mut ArmScratch::new(arm), &q);
                tf.transforms.push(TransformStamped {
                    header: Header::new(stamp, base_frame.clone()),
                    child_frame_id: format!("{name}/{side}_tool_base"),
                    transform: transform_from_iso(
                        &(base_from_ee * hp.mounts[side.index()].ee_from_t0()),
                    ),
                });
            }
            placements.push(HumanoidPlacement {
                name: name.clone(),
                robot: hp.robot.clone(),
                base: PoseStamped {
                    header: Header::new(stamp, "world"),
                    pose: pose_from_iso(&world_from_base),
                },
                left_mount: mount_msg(Side::Left),
                right_mount: mount_msg(Side::Right),
                table_height: placement.table_height,
                ports: reach
                    .iter()
                    .filter(|r| r.humanoid == hp.humanoid)
                    .map(|r| PortReach {
                        port: r.port as u32,
                        arm: r.arm.name().into(),
                        n_targets: r.samples as u32,
                        predicted_reach: r.predicted,
                        verified_reach: r.rate,
                    })
                    .collect(),
            });
        }
        let summary: Vec<String> = reach
            .iter()
            .map(|r| format!("port {} {:.1} %", r.port, 100.0 * r.rate))
            .collect();
        let result = PlanPlacementResult {
            success: true,
            message: format!(
                "{} with {} for {}: table {:.3} m; IK-verified reach {}; library {:.3} s (node {:.3} s)",
                procedure.name,
                method,
                g.robots.join(", "),
                placement.table_height,
                summary.join(", "),
                elapsed,
                t_start.elapsed().as_secs_f64()
            ),
            placements: placements.clone(),
            elapsed_s: elapsed,
        };
        Ok((result, Outputs { placements, tf }))
    }

    /// Run one job: feedback, the result to the host, and the bag.
    fn serve(&mut self, job: Job) {
        let label = goal_label(&job.id);
        let bag = RefCell::new(None);
        let mut bag_note = String::new();
        if self.cfg.record {
            let stamp = chrono_like_stamp();
            let dir = self.cfg.bag_dir.join(format!("placement_{stamp}_{label}"));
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
        let outcome = self.run(&job, &bag);
        let (status, mut result, outputs) = match outcome {
            Ok((r, o)) => (GoalEndStatus::Succeeded, r, Some(o)),
            Err(Stop::Canceled) => (
                GoalEndStatus::Canceled,
                PlanPlacementResult {
                    success: false,
                    message: "canceled by the client".into(),
                    ..Default::default()
                },
                None,
            ),
            Err(Stop::Failed(m)) => (
                GoalEndStatus::Aborted,
                PlanPlacementResult {
                    success: false,
                    message: m,
                    ..Default::default()
                },
                None,
            ),
        };
        if bag.borrow().is_some() {
            result.message.push_str(&bag_note);
        }
        let result_topic = format!("{}/result", self.topics.action);
        record(&bag, &self.log, &result_topic, BagQos::RELIABLE, &result);
        if let Some(o) = &outputs {
            for p in &o.placements {
                record(
                    &bag,
                    &self.log,
                    &format!("{}/{}", self.topics.placements, p.name),
                    BagQos::LATCHED,
                    p,
                );
            }
            record(
                &bag,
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
        match status {
            GoalEndStatus::Succeeded => self.log.info(format!("goal {label}: {}", result.message)),
            _ => self
                .log
                .warn(format!("goal {label} {status:?}: {}", result.message)),
        }
        let _ = self
            .tx
            .send(FromWorker::Done(job.id, status, result, outputs));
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

fn main() {
    trocar_node::runtime::main_with(NODE, run);
}

fn run() -> Result<(), BoxError> {
    let mut ros = RosNode::start(NODE, &specs())?;
    let (cfg, result_timeout) = config(&ros)?;
    let log = ros.log.clone();
    let action_name = ros.name("~/plan_placement")?;
    let topics = Topics {
        action: action_name.to_string(),
        feedback: format!("{action_name}/_action/feedback"),
        placements: ros.names.resolve("~/placements")?,
        tf_static: ros.names.resolve("/tf_static")?,
    };
    let server = ros.node.ros_action_server::<PlanPlacement>(
        &action_name,
        ActionServerQosPolicies {
            goal_service: qos::services(),
            result_service: qos::services(),
            cancel_service: qos::services(),
            feedback_publisher: qos::reliable(),
            status_publisher: qos::latched(1),
        },
    )?;
    let mut host = ActionHost::new(server, result_timeout, log.clone());
    let tf_pub = ros
        .node
        .ros_publisher::<TFMessage>(&ros.name("/tf_static")?, &qos::latched(1))?;
    let mut placement_pubs: BTreeMap<String, ros2_client::Publisher<HumanoidPlacement>> =
        BTreeMap::new();
    // /tf_static carries every frame this node has placed (later plans replace a humanoid's frames).
    let mut tf_frames: BTreeMap<String, TransformStamped> = BTreeMap::new();

    let (tx, rx) = mpsc::channel::<FromWorker>();
    let (job_tx, job_rx) = mpsc::channel::<Job>();
    let worker_thread = {
        let mut worker = Worker {
            cfg,
            topics: topics.clone(),
            log: log.clone(),
            models: BTreeMap::new(),
            tx,
            context: ros.context.clone(),
        };
        std::thread::Builder::new()
            .name("placement-worker".into())
            .spawn(move || {
                while let Ok(job) = job_rx.recv() {
                    worker.serve(job);
                    let _ = worker.tx.send(FromWorker::Idle);
                }
            })?
    };
    log.info(format!(
        "{} up (domain {}): action {action_name}, placements on {}/<humanoid>, frames on {}",
        ros.names.fully_qualified(),
        ros.domain_id,
        topics.placements,
        topics.tf_static
    ));

    // The running goal: its id and cancel flag (the worker may still be finishing a canceled goal).
    let mut running: Option<(GoalId, Arc<AtomicBool>)> = None;
    while !ros.shutdown.is_set() {
        for ev in host.poll() {
            match ev {
                ActionEvent::NewGoal { req, id, goal } => {
                    host.accept(req, id);
                    let label = goal_label(&id);
                    if let Some((busy, _)) = &running {
                        let msg = format!(
                            "busy: goal {} is running; this node plans one goal at a time (retry when it ends, or cancel it)",
                            goal_label(busy)
                        );
                        log.warn(format!("goal {label} aborted: {msg}"));
                        host.finish(
                            id,
                            GoalEndStatus::Aborted,
                            PlanPlacementResult {
                                success: false,
                                message: msg,
                                ..Default::default()
                            },
                        );
                        continue;
                    }
                    log.info(format!(
                        "goal {label}: procedure '{}', robots [{}], method '{}', n_targets {}, seed {}, {} explicit ports",
                        goal.procedure, goal.robots.join(", "), goal.method, goal.n_targets, goal.seed, goal.ports.len()
                    ));
                    let cancel = Arc::new(AtomicBool::new(false));
                    running = Some((id, cancel.clone()));
                    if job_tx.send(Job { id, goal, cancel }).is_err() {
                        host.finish(
                            id,
                            GoalEndStatus::Aborted,
                            PlanPlacementResult {
                                success: false,
                                message: "the worker thread is gone".into(),
                                ..Default::default()
                            },
                        );
                    }
                }
                ActionEvent::Cancel(ids) => {
                    for id in ids {
                        if let Some((rid, flag)) = &running {
                            if *rid == id {
                                flag.store(true, Ordering::SeqCst);
                            }
                        }
                        log.info(format!("goal {}: canceled", goal_label(&id)));
                        host.finish(
                            id,
                            GoalEndStatus::Canceled,
                            PlanPlacementResult {
                                success: false,
                                message: "canceled by the client".into(),
                                ..Default::default()
                            },
                        );
                    }
                }
            }
        }
        while let Ok(msg) = rx.try_recv() {
            match msg {
                FromWorker::Feedback(id, fb) => {
                    if host.status(&id) == Some(ros2_client::action::GoalStatusEnum::Executing) {
                        host.feedback(id, fb);
                    }
                }
                FromWorker::Done(id, status, result, outputs) => {
                    if let Some(o) = outputs {
                        for p in &o.placements {
                            if !placement_pubs.contains_key(&p.name) {
                                let name =
                                    ros.name(&format!("{}/{}", topics.placements, p.name))?;
                                let publisher = ros
                                    .node
                                    .ros_publisher::<HumanoidPlacement>(&name, &qos::latched(1))?;
                                placement_pubs.insert(p.name.clone(), publisher);
                            }
                            if let Err(e) = placement_pubs[&p.name].publish(p.clone()) {
                                log.warn(format!("placement publish failed: {e:?}"));
                            }
                        }
                        for t in o.tf.transforms {
                            tf_frames.insert(t.child_frame_id.clone(), t);
                        }
                        let all = TFMessage {
                            transforms: tf_frames.values().cloned().collect(),
                        };
                        if let Err(e) = tf_pub.publish(all) {
                            log.warn(format!("/tf_static publish failed: {e:?}"));
                        }
                    }
                    host.finish(id, status, result);
                }
                FromWorker::Idle => running = None,
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    log.info("shutting down");
    if let Some((_, flag)) = &running {
        flag.store(true, Ordering::SeqCst);
    }
    // The worker holds a clone of the context: let it end (a canceled goal stops at its next check)
    // so the context is dropped and the node announces that it left the graph.
    drop(job_tx);
    if !trocar_node::join_within(worker_thread, Duration::from_secs(5)) {
        log.warn("the planning worker did not stop within 5 s: leaving without announcing it");
    }
    drop(host);
    drop(tf_pub);
    drop(placement_pubs);
    ros.stop();
    Ok(())
}
