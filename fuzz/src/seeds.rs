//! The generated part of the seed corpus: map files and messages (the text seeds are plain files
//! in `fuzz/corpus/`, copied from `config/`, `robots/` and written by hand).

use anyhow::{Context, Result};
use byteorder::LittleEndian;
use serde::Serialize;
use std::path::Path;
use trocar::capmap::{build, file};
use trocar::robot::Side;
use trocar::task::procedure::Procedure;
use trocar::task::rcm::RcmOptions;
use trocar::task::targets::{sample_targets, SampleOptions};
use trocar_fuzz::arb;
use trocar_fuzz::targets::fixtures::{toy_map_options, toy_robot};
use trocar_msgs::action::PlanPlacementGoal;
use trocar_msgs::geometry_msgs::{Point, PoseArray};
use trocar_msgs::msg::{PortSpec, PortTargets};
use trocar_msgs::srv::{PlanToolBaseRequest, QueryReachabilityRequest};
use trocar_msgs::std_msgs::Header;
use trocar_node::convert::pose_from_iso;

fn put(dir: &Path, target: &str, name: &str, bytes: &[u8]) -> Result<()> {
    let d = dir.join(target);
    std::fs::create_dir_all(&d)?;
    std::fs::write(d.join(name), bytes).with_context(|| format!("{target}/{name}"))
}

/// Tip targets of the first ports of cholecystectomy (three each), in `world` at the default
/// table height.
fn port_targets() -> Result<Vec<PortTargets>> {
    let p = Procedure::load_named("cholecystectomy")?;
    let placed = p.placed(p.table.default_height)?;
    let mut out = Vec::new();
    for port in placed.ports.iter().take(2) {
        let tool = p.tool_of(port.id)?;
        let opts = SampleOptions {
            n: 3,
            seed: 5,
            rcm: RcmOptions::default(),
        };
        let set = sample_targets(&port.cone, tool, &opts)?;
        out.push(PortTargets {
            header: Header::new(Default::default(), "world"),
            port: port.id as u32,
            tool: port.tool.clone(),
            rcm: Point::new(port.rcm.x, port.rcm.y, port.rcm.z),
            tip_targets: PoseArray {
                header: Header::new(Default::default(), "world"),
                poses: set
                    .targets
                    .iter()
                    .map(|t| pose_from_iso(&t.world_from_tip))
                    .collect(),
            },
        });
    }
    Ok(out)
}

fn queries() -> Vec<QueryReachabilityRequest> {
    let robot = toy_robot();
    let arm = robot.arm(Side::Left);
    let mut s = trocar::kinematics::ArmScratch::new(arm);
    let q = &robot.config.arm(Side::Left).nominal;
    let pose = pose_from_iso(&trocar::kinematics::fk(arm, &mut s, q));
    let req = |robot: &str, arm: &str, frame: &str, n: usize| QueryReachabilityRequest {
        robot: robot.into(),
        arm: arm.into(),
        poses: PoseArray {
            header: Header::new(Default::default(), frame),
            poses: vec![pose; n],
        },
    };
    vec![
        req("toy", "left", "pelvis", 3),
        req("toy", "right", "toy/pelvis", 2),
        req("loading", "left", "pelvis", 1),
        req("g1", "left", "pelvis", 1),
    ]
}

fn goals(targets: &[PortTargets]) -> Vec<PlanPlacementGoal> {
    let spec = |t: &PortTargets, humanoid: &str, arm: &str| PortSpec {
        id: t.port,
        tool: t.tool.clone(),
        rcm: t.rcm,
        humanoid: humanoid.into(),
        arm: arm.into(),
        tip_targets: t.tip_targets.clone(),
    };
    let goal = |ports, method: &str| PlanPlacementGoal {
        procedure: "cholecystectomy".into(),
        ports,
        robots: vec!["g1".into(), "g1".into()],
        method: method.into(),
        n_targets: 8,
        seed: 3,
    };
    vec![
        goal(Vec::new(), ""),
        goal(vec![spec(&targets[0], "g1_0", "right")], "every-port"),
        goal(vec![spec(&targets[1], "", "")], "exact"),
    ]
}

fn both<T: Serialize>(dir: &Path, target: &str, kind: u8, name: &str, v: &T) -> Result<()> {
    put(dir, target, name, &arb::to_bytes(v)?)?;
    let mut wire = vec![kind];
    wire.extend(cdr_encoding::to_vec::<T, LittleEndian>(v).map_err(|e| anyhow::anyhow!("{e}"))?);
    put(dir, "ros_wire", &format!("{target}-{name}"), &wire)
}

/// Write the generated seeds under `dir/<target>/`.
pub fn write(dir: &Path) -> Result<()> {
    let robot = toy_robot();
    let (map, _) = build(&robot, Side::Left, &toy_map_options(), &|_| {})?;
    let bytes = file::to_bytes(&map);
    put(dir, "capmap_file", "toy-left.capmap", &bytes)?;
    let meta_len = u32::from_le_bytes(bytes[12..16].try_into()?) as usize;
    let mut header = bytes[64..64 + meta_len].to_vec();
    while header.last() == Some(&b' ') {
        header.pop();
    }
    header.push(0);
    header.extend_from_slice(&bytes[64 + meta_len..]);
    put(dir, "capmap_header", "toy-left", &header)?;
    for (i, q) in queries().iter().enumerate() {
        both(dir, "query_reachability", 0, &format!("query-{i}"), q)?;
    }
    let targets = port_targets()?;
    for (i, t) in targets.iter().enumerate() {
        let req = PlanToolBaseRequest {
            targets: t.clone(),
            roll_samples: [0, 4][i % 2],
        };
        both(dir, "plan_tool_base", 1, &format!("port-{}", t.port), &req)?;
        both(dir, "port_targets", 2, &format!("port-{}", t.port), t)?;
    }
    for (i, g) in goals(&targets).iter().enumerate() {
        both(dir, "plan_placement", 3, &format!("goal-{i}"), g)?;
    }
    Ok(())
}
