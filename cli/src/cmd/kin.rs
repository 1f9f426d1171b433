//! `trocar robot info`, `trocar fk`, `trocar ik`.

use crate::util::{at_most, load_robot, parse_list, print_json, r12};
use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use serde_json::json;
use trocar::geometry::{pose_from_xyz_quat, xyz_quat};
use trocar::kinematics::ik::IkScratch;
use trocar::kinematics::{
    fk_all, ik as solve_ik, ArmScratch, CollisionScratch, IkOptions, IkTarget, SelfCollision,
};
use trocar::robot::limits::MAX_LENGTH;
use trocar::robot::Side;

/// Most IK solutions one `ik` returns.
const MAX_SOLUTIONS: u64 = 1000;

#[derive(Subcommand)]
pub enum RobotCmd {
    /// Base frame and, per arm, joints, limits, end-effector frame and offset.
    Info {
        /// Robot name (robots/<name>) or path to a robot.yaml.
        #[arg(long)]
        robot: String,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
pub struct FkArgs {
    #[arg(long)]
    robot: String,
    #[arg(long)]
    arm: String,
    /// Joint values (rad; m for prismatic joints), comma-separated, in chain order; each within
    /// ±4π rad (±100 m).
    #[arg(long, allow_hyphen_values = true)]
    joints: String,
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct IkArgs {
    #[arg(long)]
    robot: String,
    #[arg(long)]
    arm: String,
    /// Target pose of the end-effector in the base frame: x,y,z,qx,qy,qz,qw (x, y, z within
    /// ±100 m).
    #[arg(long, allow_hyphen_values = true)]
    pose: String,
    /// Reach the position only (orientation free).
    #[arg(long)]
    position_only: bool,
    /// Return up to this many distinct solutions (at most 1000).
    #[arg(long, default_value_t = 1)]
    max_solutions: usize,
    /// Only return self-collision-free solutions.
    #[arg(long)]
    collision_free: bool,
    /// Random restarts seed.
    #[arg(long, default_value_t = IkOptions::default().seed)]
    seed: u64,
    #[arg(long)]
    json: bool,
}

pub fn robot(cmd: RobotCmd) -> Result<()> {
    let RobotCmd::Info { robot, json } = cmd;
    let robot = load_robot(&robot)?;
    let arms: serde_json::Map<String, serde_json::Value> = Side::BOTH
        .iter()
        .map(|&side| {
            let arm = robot.arm(side);
            let cfg = robot.config.arm(side);
            let v = json!({
                "dof": arm.dof(),
                "joints": arm.joint_names,
                "limits": arm.lower.iter().zip(&arm.upper).map(|(l, u)| [*l, *u]).collect::<Vec<_>>(),
                "tip_link": arm.tip_link,
                "ee_frame": arm.ee_frame,
                "ee_offset": { "xyz": cfg.ee_offset.xyz, "rpy": cfg.ee_offset.rpy },
                "nominal": arm.nominal,
                "reach_bound": arm.reach_bound(),
            });
            (side.name().to_string(), v)
        })
        .collect();
    let v = json!({
        "name": robot.name(),
        "base_frame": robot.config.base_frame,
        "model_hash": robot.model_hash,
        "standing_base_height": robot.config.standing_base_height,
        "crouch_range": robot.config.crouch_range,
        "footprint": { "length": robot.config.footprint.length, "width": robot.config.footprint.width, "x_offset": robot.config.footprint.x_offset },
        "tool_mount_translation": robot.config.tool_mount.translation,
        "collision_shapes": robot.shapes.len(),
        "missing_meshes": robot.missing_meshes,
        "arms": arms,
    });
    if json {
        print_json(&v);
    } else {
        println!(
            "robot {} (base frame {}), model {}",
            robot.name(),
            robot.config.base_frame,
            &robot.model_hash[..12]
        );
        for side in Side::BOTH {
            let arm = robot.arm(side);
            println!("  {side} arm: {} DoF -> {}", arm.dof(), arm.ee_frame);
            for (i, n) in arm.joint_names.iter().enumerate() {
                println!("    {n:32} [{:+.4}, {:+.4}]", arm.lower[i], arm.upper[i]);
            }
        }
    }
    Ok(())
}

pub fn fk(a: FkArgs) -> Result<()> {
    let robot = load_robot(&a.robot)?;
    let side: Side = a.arm.parse()?;
    let arm = robot.arm(side);
    let q = parse_list(&a.joints, "--joints")?;
    if q.len() != arm.dof() {
        bail!(
            "--joints: the {side} arm of {} has {} joints, got {}",
            robot.name(),
            arm.dof(),
            q.len()
        );
    }
    robot
        .check_arm_values(side, &q)
        .map_err(|e| anyhow::anyhow!("--joints: {e}"))?;
    let mut s = ArmScratch::new(arm);
    let ee = fk_all(arm, &mut s, &q).to_iso();
    let coll = SelfCollision::new(&robot, side);
    let hit = coll.first_collision(&s, &mut CollisionScratch::default());
    let p = xyz_quat(&ee);
    let within = arm.within_limits(&q, 0.0);
    let v = json!({
        "position": [r12(p[0]), r12(p[1]), r12(p[2])],
        "quaternion": [r12(p[3]), r12(p[4]), r12(p[5]), r12(p[6])],
        "frame": robot.config.base_frame,
        "ee_frame": arm.ee_frame,
        "collision": hit.is_some(),
        "colliding_links": hit.map(|(x, y)| [robot.tree.link_names[x].clone(), robot.tree.link_names[y].clone()]),
        "within_limits": within,
    });
    if a.json {
        print_json(&v);
    } else {
        println!(
            "{} in {}: position {:?} quaternion(xyzw) {:?} collision {}",
            arm.ee_frame,
            robot.config.base_frame,
            &p[..3],
            &p[3..],
            hit.is_some()
        );
    }
    Ok(())
}

pub fn ik(a: IkArgs) -> Result<()> {
    let robot = load_robot(&a.robot)?;
    let side: Side = a.arm.parse()?;
    let arm = robot.arm(side);
    let values = parse_list(&a.pose, "--pose")?;
    if let Some(v) = values.iter().take(3).find(|v| v.abs() > MAX_LENGTH) {
        bail!("--pose: position {v:?} is not within ±{MAX_LENGTH} m");
    }
    let pose = pose_from_xyz_quat(&values).map_err(|e| anyhow::anyhow!("--pose: {e}"))?;
    if a.max_solutions == 0 {
        bail!("--max-solutions must be at least 1");
    }
    at_most("--max-solutions", a.max_solutions as u64, MAX_SOLUTIONS)?;
    let target = if a.position_only {
        IkTarget::Position(pose.translation.vector)
    } else {
        IkTarget::Pose(pose)
    };
    let opts = IkOptions {
        max_solutions: a.max_solutions,
        max_attempts: IkOptions::default().max_attempts.max(16 * a.max_solutions),
        seed: a.seed,
        ..IkOptions::default()
    };
    let coll = SelfCollision::new(&robot, side);
    let mut fk_s = ArmScratch::new(arm);
    let mut cs = CollisionScratch::default();
    let mut flags = Vec::new();
    let seeds: Vec<&[f64]> = vec![&arm.nominal];
    let out = solve_ik(
        arm,
        &mut IkScratch::new(arm),
        &target,
        &opts,
        &seeds,
        &mut |q| {
            fk_all(arm, &mut fk_s, q);
            let c = coll.check(&fk_s, &mut cs);
            if a.collision_free && c {
                return false;
            }
            flags.push(c);
            true
        },
    );
    let sols: Vec<_> = out
        .solutions
        .iter()
        .zip(&flags)
        .map(|(s, c)| {
            json!({
                "joints": s.q,
                "position_error": s.position_error,
                "angle_error": s.angle_error,
                "collision": c,
            })
        })
        .collect();
    let v = json!({
        "robot": robot.name(),
        "arm": side.name(),
        "frame": robot.config.base_frame,
        "target": xyz_quat(&pose),
        "position_only": a.position_only,
        "solutions": sols,
        "attempts": out.attempts,
        "iterations": out.iterations,
    });
    if a.json {
        print_json(&v);
    } else if sols.is_empty() {
        println!("no solution found ({} attempts)", out.attempts);
    } else {
        for s in &out.solutions {
            println!(
                "q = {:?}  (|dp| {:.2e} m, |dθ| {:.2e} rad)",
                s.q, s.position_error, s.angle_error
            );
        }
    }
    Ok(())
}
