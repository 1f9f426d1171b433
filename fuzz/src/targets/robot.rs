//! The robot description: URDF text ([`urdf`]), `robot.yaml` ([`robot_yaml`]) and the two together
//! ([`robot`]), each model that loads then used as `trocar robot info`, `fk`, `ik` and `capmap
//! build` use it.

use crate::targets::Outcome;
use std::path::Path;
use trocar::capmap::{Grid, GridParams};
use trocar::kinematics::ik::IkScratch;
use trocar::kinematics::{
    fk_all, ik, ArmScratch, CollisionScratch, IkOptions, IkTarget, SelfCollision,
};
use trocar::robot::{Robot, RobotConfig, Side, UrdfTree};

/// The toy humanoid of the seeds (4-DoF arms), used where an input gives no URDF.
pub const TOY_URDF: &str = include_str!("../../fixtures/toy.urdf");
pub const TOY_YAML: &str = include_str!("../../fixtures/toy.yaml");
/// Separates `robot.yaml` from the URDF in a [`robot`] input.
pub const SEPARATOR: &str = "\n#--- urdf ---\n";

/// URDF text: parsed, checked as a tree, every link posed.
pub fn urdf(data: &[u8]) -> Outcome {
    let text = std::str::from_utf8(data).map_err(|e| format!("not UTF-8: {e}"))?;
    let tree = UrdfTree::from_xml(text).map_err(|e| e.to_string())?;
    for base in [0, tree.link_names.len() / 2] {
        if base < tree.link_names.len() {
            let poses = tree.link_poses(base, |j| (j.lower + j.upper) / 2.0);
            std::hint::black_box(poses);
        }
    }
    if let (Some(a), Some(b)) = (tree.link_names.first(), tree.link_names.last()) {
        let (a, b) = (
            tree.link(a).map_err(|e| e.to_string())?,
            tree.link(b).map_err(|e| e.to_string())?,
        );
        std::hint::black_box(tree.path(a, b).ok());
    }
    Ok(())
}

/// `robot.yaml` text alone.
pub fn robot_yaml(data: &[u8]) -> Outcome {
    let text = std::str::from_utf8(data).map_err(|e| format!("not UTF-8: {e}"))?;
    RobotConfig::from_yaml(text, Path::new("robot.yaml")).map_err(|e| e.to_string())?;
    Ok(())
}

/// `robot.yaml`, [`SEPARATOR`], URDF (without the separator: the toy URDF), written as
/// `robot.yaml` and `robot.urdf` in a directory of their own and loaded with [`Robot::load`]
/// (so `urdf:` may name any file); meshes are absent.
pub fn robot(data: &[u8]) -> Outcome {
    let text = std::str::from_utf8(data).map_err(|e| format!("not UTF-8: {e}"))?;
    let (yaml, urdf) = text.split_once(SEPARATOR).unwrap_or((text, TOY_URDF));
    let dir = std::env::temp_dir().join(format!("trocar-fuzz-robot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let yaml_path = dir.join("robot.yaml");
    std::fs::write(&yaml_path, yaml).map_err(|e| e.to_string())?;
    std::fs::write(dir.join("robot.urdf"), urdf).map_err(|e| e.to_string())?;
    let robot = Robot::load(&yaml_path).map_err(|e| e.to_string())?;
    for side in Side::BOTH {
        use_arm(&robot, side)?;
    }
    std::hint::black_box(robot.mirror_signs(Side::Left));
    Ok(())
}

/// FK at the nominal configuration, IK back to it, self-collision, the reach bound and the map
/// build box.
fn use_arm(robot: &Robot, side: Side) -> Outcome {
    let arm = robot.arm(side);
    let q = robot.config.arm(side).nominal.clone();
    robot
        .check_arm_values(side, &q)
        .map_err(|e| e.to_string())?;
    let mut s = ArmScratch::new(arm);
    let f = fk_all(arm, &mut s, &q);
    let coll = SelfCollision::new(robot, side);
    std::hint::black_box(coll.check(&s, &mut CollisionScratch::default()));
    let opts = IkOptions {
        max_attempts: 2,
        max_iterations: 20,
        ..IkOptions::default()
    };
    let target = IkTarget::Pose(f.to_iso());
    let out = ik(
        arm,
        &mut IkScratch::new(arm),
        &target,
        &opts,
        &[&q],
        &mut |_| true,
    );
    std::hint::black_box(out);
    std::hint::black_box(arm.reach_bound());
    let params = GridParams {
        voxel: 0.05,
        directions: 4,
        rolls: 2,
    };
    let bbox = Grid::box_for_arm(&params, arm);
    // The build refuses boxes past its size limit; any other box gives a grid.
    if let Err(e) = Grid::new(params, bbox) {
        return Err(format!("grid: {e}"));
    }
    Ok(())
}
