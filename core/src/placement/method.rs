//! The placement methods and [`plan`], which runs one on a procedure.
//!
//! | [`Method`] | what | reference |
//! |---|---|---|
//! | `heuristic` | Sec. IV-C formula, default mount | *Heuristic* |
//! | `base` | votes H with the default mount only, decode | *Optimize Base* |
//! | `base-mount` | votes H over the mount set, decode (eq. decode_bimanual) | *Optimize Base+Mount* |
//! | `exact` | exact objective, coarse-to-fine search, joint placement ([`super::exact`]) | beyond |
//! | `every-port` (default) | worst port first, IK in the loop, open assignments ([`super::every_port`]) | beyond |
//!
//! Options ([`PlanOptions`]) deserialize from YAML or JSON, e.g.
//! ```yaml
//! method: every-port      # every-port | exact | base-mount | base | heuristic
//! optimization_samples: 300
//! grid: { step: 0.05, yaw_step_deg: 10, height_step: 0.04 }
//! mounts: { range_deg: 30, step_deg: 15 }
//! ```
//! The seams are small traits: [`super::targets::TargetGenerator`] (where targets come from),
//! [`super::evaluate::Evaluator`] (how reach is measured) and [`super::evaluate::IkSolver`].
//!
//! Every humanoid of a procedure shares the table (one table height). The vote methods choose the
//! humanoids' bins jointly with [`super::decode::choose`] (footprint spacing); the exact method also
//! keeps the robots' arms apart.

use super::base_grid::BaseGridOptions;
use super::every_port::EveryPortOptions;
use super::exact::ExactOptions;
use super::mount::{Mount, MountOptions};
use super::setup::{clear_at, setups, trace};
use super::targets::{PortTargets, TaskTargets};
use super::vote::Weighting;
use super::PlacementError;
use super::RobotModel;
use crate::cancel::Cancel;
use crate::robot::Side;
use crate::task::base_region::{BasePose, StanceRule};
use crate::task::procedure::Procedure;
use serde::{Deserialize, Serialize};
use std::time::Instant;

pub use super::exact_planner::exact_objective;
pub use super::plot::floor_figure;

/// A placement method (tagged by name in YAML and on the CLI).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Heuristic,
    Base,
    BaseMount,
    Exact,
    EveryPort,
}

impl Method {
    pub const ALL: [Method; 5] = [
        Method::Heuristic,
        Method::Base,
        Method::BaseMount,
        Method::Exact,
        Method::EveryPort,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Method::Heuristic => "heuristic",
            Method::Base => "base",
            Method::BaseMount => "base-mount",
            Method::Exact => "exact",
            Method::EveryPort => "every-port",
        }
    }

    /// The row label of Table II.
    pub fn label(self) -> &'static str {
        match self {
            Method::Heuristic => "Heuristic",
            Method::Base => "Optimize Base",
            Method::BaseMount => "Optimize Base+Mount",
            Method::Exact => "Exact objective (ours)",
            Method::EveryPort => "Every port (ours)",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = PlacementError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "heuristic" => Ok(Method::Heuristic),
            "base" => Ok(Method::Base),
            "base-mount" | "base+mount" => Ok(Method::BaseMount),
            "exact" => Ok(Method::Exact),
            "every-port" => Ok(Method::EveryPort),
            o => Err(PlacementError::options(
                "method",
                format!("unknown method '{o}' (heuristic, base, base-mount, exact, every-port)"),
            )),
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Everything a placement run is told.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlanOptions {
    pub method: Method,
    pub grid: BaseGridOptions,
    pub mounts: MountOptions,
    pub exact: ExactOptions,
    pub every_port: EveryPortOptions,
    /// Optimization targets per port (the evaluation set is separate).
    pub optimization_samples: usize,
    /// Best bins per humanoid and table height considered when pairing humanoids.
    pub pair_top_k: usize,
    /// Vote weight of a tool-base target (the vote methods).
    pub weighting: Weighting,
    /// Optimization targets per port that vote (a prefix of the optimization sample; the exact
    /// objective uses them all).
    pub vote_targets: usize,
    /// Tool-base candidates per target that vote (evenly spaced; 0: all).
    pub vote_candidates: usize,
    /// Pool factor of the map voxels in the votes (0: the largest with pooled voxels no bigger than
    /// a base cell; 1: exact).
    pub vote_pool: u32,
    /// How S_B keeps the robot's body off the table and patient (every method).
    pub stance: StanceRule,
    /// Set by the caller to stop early: the every-port and exact methods return the best found so
    /// far (infeasible when none); not part of the YAML.
    #[serde(skip)]
    pub cancel: Cancel,
    /// A previous plan of the same robots, procedure and table to start from (the every-port
    /// method; see [`super::every_port::WarmStart`]); not part of the YAML.
    #[serde(skip)]
    pub warm_start: Option<std::sync::Arc<super::every_port::WarmStart>>,
}

impl Default for PlanOptions {
    fn default() -> Self {
        PlanOptions {
            method: Method::EveryPort,
            grid: BaseGridOptions::default(),
            mounts: MountOptions::default(),
            exact: ExactOptions::default(),
            every_port: EveryPortOptions::default(),
            optimization_samples: 300,
            pair_top_k: 256,
            weighting: Weighting::default(),
            vote_targets: 64,
            vote_candidates: 4,
            vote_pool: 0,
            stance: StanceRule::default(),
            cancel: Cancel::default(),
            warm_start: None,
        }
    }
}

impl PlanOptions {
    /// Options from YAML (or JSON); unknown fields are refused.
    pub fn from_yaml(text: &str) -> Result<PlanOptions, PlacementError> {
        crate::yaml::from_str(text).map_err(|e| PlacementError::options("config", e.to_string()))
    }
}

/// A procedure with its humanoids and optimization targets.
pub struct Problem<'a> {
    pub procedure: &'a Procedure,
    /// The robot of each humanoid (index = the procedure's `humanoid`).
    pub robots: Vec<&'a RobotModel>,
    /// Optimization targets of every port.
    pub targets: &'a TaskTargets,
}

impl<'a> Problem<'a> {
    /// Check that the robots fit the procedure: one robot per humanoid, at most two ports each.
    pub fn new(
        procedure: &'a Procedure,
        robots: Vec<&'a RobotModel>,
        targets: &'a TaskTargets,
    ) -> Result<Problem<'a>, PlacementError> {
        check_robots(procedure, robots.len())?;
        Ok(Problem {
            procedure,
            robots,
            targets,
        })
    }

    /// The targets of the port held by `side` of humanoid `h`.
    pub fn port(&self, h: usize, side: Side) -> Option<&'a PortTargets> {
        self.targets.arm_port(h, side)
    }
}

/// The robot count a procedure needs: errors when it has more ports than the robots have arms, or
/// assigns its ports to a different number of humanoids.
pub fn check_robots(procedure: &Procedure, robots: usize) -> Result<(), PlacementError> {
    if procedure.ports.len() > 2 * robots {
        return Err(PlacementError::TooManyPorts {
            procedure: procedure.name.clone(),
            ports: procedure.ports.len(),
            robots,
            arms: 2 * robots,
        });
    }
    // Open humanoids (`humanoid: any`) are assigned by the planner: any robot count with enough
    // arms that covers the fixed humanoids will do.
    let fixed = procedure
        .ports
        .iter()
        .filter(|p| !p.humanoid_open)
        .map(|p| p.humanoid + 1)
        .max()
        .unwrap_or(0);
    let open = procedure.ports.iter().any(|p| p.humanoid_open);
    let needed = if open {
        fixed.max(robots.min(procedure.ports.len()))
    } else {
        procedure.humanoid_count()
    };
    if needed != robots {
        return Err(PlacementError::RobotCount {
            procedure: procedure.name.clone(),
            needed,
            given: robots,
        });
    }
    Ok(())
}

/// One humanoid's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HumanoidPlacement {
    pub humanoid: usize,
    pub robot: String,
    pub base: BasePose,
    /// Mount of the left and the right arm (the default mount for an arm without a port).
    pub mounts: [Mount; 2],
    /// (port id, arm).
    pub ports: Vec<(usize, Side)>,
    /// The method's own score of this humanoid (votes for the vote methods, the exact objective
    /// for `exact`, None for the heuristic).
    pub score: Option<f64>,
    /// Exact objective of this base (fraction of optimization targets covered by the map, per arm
    /// with a port: left, right).
    pub map_coverage: [Option<f64>; 2],
    /// What the method had to adjust, if anything (e.g. the heuristic's projection into S_B).
    pub note: Option<String>,
}

/// Whether a placement was found.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "kebab-case")]
pub enum Status {
    Feasible,
    /// No feasible placement (like the reference's blank cells): why.
    Infeasible {
        reason: String,
    },
}

/// The result of [`plan`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Placement {
    pub method: Method,
    pub procedure: String,
    #[serde(flatten)]
    pub status: Status,
    pub table_height: f64,
    pub humanoids: Vec<HumanoidPlacement>,
    /// Robot–robot arm/tool overlap at the representative configurations (None: not checked).
    pub robots_clear: Option<bool>,
    pub seconds: f64,
    /// Planned from a previous plan ([`PlanOptions::warm_start`]) rather than from scratch.
    pub warm_start: bool,
}

impl Placement {
    pub fn feasible(&self) -> bool {
        self.status == Status::Feasible
    }
}

/// Run `opts.method` on `problem`.
pub fn plan(problem: &Problem, opts: &PlanOptions) -> Result<Placement, PlacementError> {
    let t = Instant::now();
    // Every-port builds the setups of each assignment itself and keeps the robots apart.
    let setups = match opts.method {
        Method::EveryPort => Vec::new(),
        _ => setups(problem, opts)?,
    };
    trace("setup", &t);
    let h0 = problem.targets.h0;
    let out = match opts.method {
        Method::Heuristic => super::heuristic::plan_heuristic(problem, &setups, t),
        Method::Base | Method::BaseMount => super::voting::plan_votes(problem, &setups, opts, t),
        Method::Exact => super::exact_planner::plan_exact(problem, &setups, opts, t),
        Method::EveryPort => super::every_port::plan_every_port(problem, opts, t),
    };
    let mut out = out?;
    trace("method", &t);
    // Robot–robot check of the result (all methods; the exact method already enforced it).
    if out.feasible() && out.robots_clear.is_none() {
        out.robots_clear = Some(clear_at(&setups, &out, h0, &opts.exact));
    }
    trace("robot-robot check", &t);
    out.seconds = t.elapsed().as_secs_f64();
    Ok(out)
}
