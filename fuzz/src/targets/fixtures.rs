//! What the request targets run against, made once per process: the capability-map server's
//! states (the toy robot's map ready, one robot loading, one failed), the port planner's tools and
//! limits, and the placement node's configuration.

use crate::targets::robot::{TOY_URDF, TOY_YAML};
use nalgebra::{Isometry3, Translation3, Vector3};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::AtomicU64;
use std::sync::{Arc, Mutex, OnceLock};
use trocar::capmap::{build, BuildOptions, GridParams, Sampler};
use trocar::robot::{Robot, RobotConfig, Side};
use trocar_capmap_server::{Served, State};
use trocar_msgs::msg::PortTargets;
use trocar_node::args::RosArgs;
use trocar_node::params::Params;
use trocar_placement_node::config::Config;
use trocar_port_planner::{Limits, Tools};

/// The capmap server's default `query.max_poses`.
pub const MAX_POSES: usize = 20_000;
/// Optimisation targets per port sampled for a fuzzed goal (the node's default is 300: smaller
/// keeps a goal within the time of one input; the code path is the same).
pub const OPTIMIZATION_SAMPLES: usize = 16;

/// The toy robot.
pub fn toy_robot() -> Robot {
    let cfg =
        RobotConfig::from_yaml(TOY_YAML, Path::new("toy.yaml")).expect("the toy robot.yaml loads");
    Robot::from_parts(cfg, TOY_URDF, &|_| None).expect("the toy robot loads")
}

/// The toy robot's left-arm map on a coarse grid (the seeds of the map targets are of this kind).
pub fn toy_map_options() -> BuildOptions {
    BuildOptions {
        grid: GridParams {
            voxel: 0.08,
            directions: 12,
            rolls: 2,
        },
        sampler: Sampler::Random,
        samples: Some(20_000),
        ..BuildOptions::default()
    }
}

/// The server's states: `toy` ready, `loading` loading, `broken` failed.
pub fn served() -> &'static BTreeMap<String, State> {
    static S: OnceLock<BTreeMap<String, State>> = OnceLock::new();
    S.get_or_init(|| {
        let robot = toy_robot();
        let (map, _) =
            build(&robot, Side::Left, &toy_map_options(), &|_| {}).expect("the toy map builds");
        let mount = Vector3::from(robot.config.tool_mount.translation);
        let served = Served {
            t0_to_ee: Isometry3::from_parts(Translation3::from(-mount), Default::default()),
            robot: Arc::new(robot),
            map: Arc::new(map),
            file_hash: "0".repeat(64),
            loaded: Default::default(),
        };
        BTreeMap::from([
            ("toy".to_string(), State::Ready(served)),
            (
                "loading".to_string(),
                State::Loading(Arc::new(AtomicU64::new(7))),
            ),
            (
                "broken".to_string(),
                State::Failed("the map file is corrupt".into()),
            ),
        ])
    })
}

/// The port planner with its default limits: `plan` on `t`, a refusal as the error.
pub fn plan_tool_base(t: &PortTargets, roll_samples: u32) -> Result<(), String> {
    static TOOLS: Mutex<Option<Tools>> = Mutex::new(None);
    let limits = Limits {
        roll_samples: 12,
        max_targets: 5000,
        max_output_poses: 3500,
    };
    let mut guard = TOOLS
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let tools = guard.get_or_insert_with(Tools::default);
    let out = trocar_port_planner::plan(tools, t, roll_samples, &limits)?;
    let n = t.tip_targets.poses.len();
    assert!(
        out.target_valid.len() == n && out.target_reason.len() == n,
        "a result has one validity and one reason per target"
    );
    assert!(
        out.tool_base_poses.poses.len() <= limits.max_output_poses,
        "a result stays within max_output_poses"
    );
    Ok(())
}

/// The placement node's configuration from its default parameters, with smaller target counts
/// (`eval.samples` 16, `max_targets` 200) so that a goal fits the time of one input.
pub fn placement_config() -> &'static Config {
    static C: OnceLock<Config> = OnceLock::new();
    C.get_or_init(|| {
        let specs = trocar_placement_node::config::specs();
        let (p, _) = Params::load(&specs, &RosArgs::default(), "/placement", "placement")
            .expect("the default parameters load");
        let (mut cfg, _) =
            trocar_placement_node::config::config(&p).expect("the defaults are valid");
        cfg.eval_samples = 16;
        cfg.max_targets = 200;
        cfg
    })
}
