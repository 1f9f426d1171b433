//! Why a port falls short: each unreached target of a port classified by the first test it fails.
//!
//! | cause | test |
//! |---|---|
//! | `wrist_limits` | the tool has no RCM-compliant tool-base pose for the tip at any sampled roll (wrist joint limits or insertion range) |
//! | `out_of_reach` | no candidate's end-effector position is reachable by position-only IK within the joint limits (self-collision ignored); the shortfall is the distance from the nearest candidate position to the map's reachable voxels (less half a voxel) |
//! | `orientation` | a position is reachable, but no candidate's full pose is (self-collision ignored) |
//! | `self_collision` | some candidate's full pose is reachable, but only in self-collision |
//!
//! The reach classified here is the reference's convention, which does not count contacts of the
//! arm or tool with the patient or the table, so no target is classified as such; the evaluation
//! gives those separately ([`PortReach::reached_clear`]). IK here uses random starts and the same
//! tolerances as the evaluation; a cause is "the first test a budget of starts could not pass".

use super::evaluate::{EvalOptions, PortReach};
use super::mount::Mount;
use super::targets::PortTargets;
use super::ArmModel;
use crate::kinematics::ik::IkScratch;
use crate::kinematics::{ik, IkOptions, IkTarget};
use nalgebra::Isometry3;
use rayon::prelude::*;
use serde::Serialize;

/// IK starts per candidate and test.
const STARTS: usize = 6;

/// The unreached targets of one port by cause.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Shortfall {
    pub port: usize,
    /// Unreached targets, and how many of them were classified (the first ones, in sample order).
    pub unreached: usize,
    pub classified: usize,
    pub out_of_reach: usize,
    /// Median distance of the out-of-reach targets from the arm's reachable voxels (cm).
    pub out_of_reach_median_cm: Option<f64>,
    pub orientation: usize,
    pub self_collision: usize,
    pub wrist_limits: usize,
    /// Arm or tool against the patient or table: not part of this reach's convention (always 0; see
    /// [`PortReach::reached_clear`]).
    pub patient_or_table: usize,
    /// One line in words.
    pub summary: String,
}

#[derive(Clone, Copy, PartialEq)]
enum Cause {
    Wrist,
    Reach(f64),
    Orientation,
    SelfCollision,
}

/// Distance from the nearest candidate position to the centres of the map's reachable voxels,
/// less half a voxel (0 inside the workspace's voxels).
fn distance_to_workspace(arm: &ArmModel, base_from_ee: &[Isometry3<f64>]) -> f64 {
    let half = arm.map.grid().params.voxel / 2.0;
    let mut best = f64::INFINITY;
    for p in base_from_ee {
        let v = p.translation.vector;
        for c in arm.centres() {
            let d2 = (v.x - c[0]).powi(2) + (v.y - c[1]).powi(2) + (v.z - c[2]).powi(2);
            best = best.min(d2);
        }
    }
    (best.sqrt() - half).max(0.0)
}

/// Classify one target's candidates ᴮT_E (as in the evaluation) by the first test none passes.
fn classify(arm: &ArmModel, base_from_ee: &[Isometry3<f64>], opts: &IkOptions) -> Cause {
    if base_from_ee.is_empty() {
        return Cause::Wrist;
    }
    let mut scratch = IkScratch::new(&arm.chain);
    let mut any = |_: &[f64]| true;
    let solves =
        |scratch: &mut IkScratch, target: IkTarget, any: &mut dyn FnMut(&[f64]) -> bool| {
            !ik(&arm.chain, scratch, &target, opts, &[], any)
                .solutions
                .is_empty()
        };
    let position = base_from_ee.iter().any(|p| {
        solves(
            &mut scratch,
            IkTarget::Position(p.translation.vector),
            &mut any,
        )
    });
    if !position {
        return Cause::Reach(distance_to_workspace(arm, base_from_ee));
    }
    let pose = base_from_ee
        .iter()
        .any(|p| solves(&mut scratch, IkTarget::Pose(*p), &mut any));
    if pose {
        Cause::SelfCollision
    } else {
        Cause::Orientation
    }
}

/// The shortfall of a port evaluated at `world_from_base` with `mount` (table height shift as in
/// the evaluation); at most `limit` unreached targets are classified.
#[allow(clippy::too_many_arguments)]
pub fn explain_port(
    arm: &ArmModel,
    world_from_base: &Isometry3<f64>,
    mount: &Mount,
    port: &PortTargets,
    shift: f64,
    reach: &PortReach,
    eval: &EvalOptions,
    limit: usize,
) -> Shortfall {
    let base_from_world = world_from_base.inverse();
    let t0_from_ee = mount.t0_from_ee();
    let opts = IkOptions {
        max_solutions: 1,
        max_attempts: STARTS,
        max_iterations: eval.max_iterations,
        position_tolerance: eval.position_tolerance,
        angle_tolerance: eval.angle_tolerance_deg.to_radians(),
        ..IkOptions::default()
    };
    let picked: Vec<u32> = reach.unreached.iter().copied().take(limit).collect();
    let causes: Vec<Cause> = picked
        .par_iter()
        .map(|&i| {
            let target = &port.targets[i as usize];
            let poses: Vec<Isometry3<f64>> = target
                .world_from_t0
                .iter()
                .map(|t0| {
                    let mut w = *t0;
                    w.translation.vector.z += shift;
                    base_from_world * w * t0_from_ee
                })
                .collect();
            let o = IkOptions {
                seed: i as u64 ^ 0x5407_f411,
                ..opts.clone()
            };
            classify(arm, &poses, &o)
        })
        .collect();
    summarize(port.port, reach.unreached.len(), &causes)
}

fn summarize(port: usize, unreached: usize, causes: &[Cause]) -> Shortfall {
    let count = |f: &dyn Fn(&Cause) -> bool| causes.iter().filter(|c| f(c)).count();
    let mut beyond: Vec<f64> = causes
        .iter()
        .filter_map(|c| match c {
            Cause::Reach(d) => Some(*d),
            _ => None,
        })
        .collect();
    beyond.sort_by(f64::total_cmp);
    let median = (!beyond.is_empty()).then(|| 100.0 * beyond[beyond.len() / 2]);
    let mut s = Shortfall {
        port,
        unreached,
        classified: causes.len(),
        out_of_reach: beyond.len(),
        out_of_reach_median_cm: median,
        orientation: count(&|c| *c == Cause::Orientation),
        self_collision: count(&|c| *c == Cause::SelfCollision),
        wrist_limits: count(&|c| *c == Cause::Wrist),
        patient_or_table: 0,
        summary: String::new(),
    };
    s.summary = words(&s);
    s
}

fn words(s: &Shortfall) -> String {
    if s.classified == 0 {
        return format!("port {}: every target reached", s.port);
    }
    let share = |n: usize| 100.0 * n as f64 / s.classified as f64;
    let mut parts = [
        (s.out_of_reach, "out of the arm's reach"),
        (s.orientation, "orientation not reachable"),
        (s.self_collision, "self-collision"),
        (s.wrist_limits, "wrist limits"),
    ];
    parts.sort_by_key(|p| std::cmp::Reverse(p.0));
    let listed: Vec<String> = parts
        .iter()
        .filter(|p| p.0 > 0)
        .map(|p| format!("{:.0} % {}", share(p.0), p.1))
        .collect();
    let reach = s
        .out_of_reach_median_cm
        .map(|d| format!(" (median {d:.1} cm outside the arm's workspace)"))
        .unwrap_or_default();
    format!(
        "port {}: {} targets unreached; of {} classified: {}{}",
        s.port,
        s.unreached,
        s.classified,
        listed.join(", "),
        if s.out_of_reach > 0 {
            reach
        } else {
            String::new()
        }
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_counts_and_median() {
        let c = [
            Cause::Reach(0.02),
            Cause::Reach(0.0),
            Cause::Reach(0.05),
            Cause::Orientation,
            Cause::SelfCollision,
            Cause::Wrist,
        ];
        let s = summarize(3, 10, &c);
        assert_eq!((s.unreached, s.classified), (10, 6));
        assert_eq!(
            (
                s.out_of_reach,
                s.orientation,
                s.self_collision,
                s.wrist_limits
            ),
            (3, 1, 1, 1)
        );
        assert!((s.out_of_reach_median_cm.unwrap() - 2.0).abs() < 1e-9);
        assert!(
            s.summary.starts_with(
                "port 3: 10 targets unreached; of 6 classified: 50 % out of the arm's reach"
            ),
            "{}",
            s.summary
        );
    }
}
