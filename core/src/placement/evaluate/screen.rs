//! The position screen: a target none of whose tool-base candidates puts the end effector in a
//! voxel the capability map reached, and whose candidate positions position-only IK (joint limits
//! kept, self-collision ignored) cannot reach either, is out of the arm's reach: full-pose IK
//! cannot reach a pose whose position alone is out of reach, so its random starts are skipped.
//!
//! Position-only IK is a relaxation of the evaluation's IK (three equations instead of six, no
//! collision filter), so a position it reaches never rules a target out; it only rules out what
//! a budget of position-only starts could not reach. Such targets sit beyond the workspace
//! boundary, which the unmapped voxels already say.

use super::SolverScratch;
use crate::kinematics::{ik, IkOptions, IkTarget};
use crate::placement::ArmModel;
use nalgebra::Vector3;

/// Whether position-only IK reaches some position of `positions` (E in the arm's base frame)
/// within `tolerance`, with `starts` random starts per distinct position (seeded by `seed`), and
/// the starts spent.
pub(crate) fn position_reachable(
    arm: &ArmModel,
    positions: impl Iterator<Item = Vector3<f64>>,
    opts: &IkOptions,
    starts: usize,
    seed: u64,
    scratch: &mut SolverScratch,
) -> (bool, u64) {
    let mut seen: Vec<Vector3<f64>> = Vec::new();
    let mut spent = 0u64;
    for (k, p) in positions.enumerate() {
        if seen.iter().any(|q| (q - p).norm() < 1e-9) {
            continue;
        }
        seen.push(p);
        let o = IkOptions {
            max_solutions: 1,
            max_attempts: starts,
            seed: seed ^ (k as u64 + 1).wrapping_mul(0xd6e8_feb8_6659_fd93),
            ..opts.clone()
        };
        let out = ik(
            &arm.chain,
            &mut scratch.ik,
            &IkTarget::Position(p),
            &o,
            &[],
            &mut |_| true,
        );
        spent += out.attempts as u64;
        if !out.solutions.is_empty() {
            return (true, spent);
        }
    }
    (false, spent)
}
