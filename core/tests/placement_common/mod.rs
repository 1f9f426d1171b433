//! Shared helpers of the placement tests: project robots with small capability maps (built in
//! memory, once per test binary) and small target sets.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex, OnceLock};
use trocar::capmap::{build, BuildOptions, GridParams};
use trocar::placement::method::{Method, PlanOptions};
use trocar::placement::targets::{ConeTargets, TargetGenerator, TaskTargets};
use trocar::placement::RobotModel;
use trocar::robot::{resolve_robot, Robot, Side};
use trocar::task::procedure::Procedure;

/// A coarse grid that builds in seconds.
pub const SMALL_GRID: GridParams = GridParams {
    voxel: 0.06,
    directions: 30,
    rolls: 6,
};

/// `name` with a small left-arm map (shared within the test binary).
pub fn model(name: &str) -> Arc<RobotModel> {
    static CACHE: OnceLock<Mutex<BTreeMap<String, Arc<RobotModel>>>> = OnceLock::new();
    let cache = CACHE.get_or_init(Default::default);
    let mut c = cache.lock().unwrap();
    c.entry(name.to_string())
        .or_insert_with(|| {
            let robot = Arc::new(Robot::load(&resolve_robot(name).unwrap()).unwrap());
            let opts = BuildOptions {
                grid: SMALL_GRID,
                samples: Some(1 << 20),
                ..BuildOptions::default()
            };
            let (map, _) = build(&robot, Side::Left, &opts, &|_| {}).unwrap();
            Arc::new(RobotModel::new(robot, Arc::new(map)).unwrap())
        })
        .clone()
}

/// `n` targets per port of a procedure.
pub fn targets(procedure: &Procedure, n: usize, seed: u64) -> TaskTargets {
    ConeTargets::default().generate(procedure, n, seed).unwrap()
}

/// A coarse, quick search of `method` for small maps.
pub fn small_opts(method: Method) -> PlanOptions {
    let mut o = PlanOptions {
        method,
        optimization_samples: 40,
        vote_targets: 20,
        vote_candidates: 2,
        ..PlanOptions::default()
    };
    o.grid.step = 0.1;
    o.grid.yaw_step_deg = 30.0;
    o.grid.height_step = 0.1;
    o.mounts.step_deg = 30.0;
    o.exact.shortlist = 6;
    o.exact.fine_starts = 2;
    o.exact.refine_starts = 1;
    o.exact.table_heights = 2;
    o.exact.min_step = 0.02;
    o.exact.min_yaw_step_deg = 2.0;
    o
}

/// [`small_opts`] a little finer, with a short every-port ranking (the every-port tests).
pub fn every_port_opts(method: Method) -> PlanOptions {
    let mut o = small_opts(method);
    o.optimization_samples = 60;
    o.grid.step = 0.08;
    o.grid.yaw_step_deg = 20.0;
    o.every_port.ik_targets = 30;
    o.every_port.table_heights = 2;
    o.every_port.polish_rounds = 1;
    o
}
