//! The IK solver seam of the evaluation (REACH-style) and its Levenberg–Marquardt implementation.

use super::{screen, EvalOptions};
use crate::kinematics::ik::IkScratch;
use crate::kinematics::{fk_all, ik, ArmScratch, CollisionScratch, IkOptions, IkTarget};
use crate::placement::ArmModel;
use nalgebra::{Isometry3, Vector3};

/// Per-thread buffers of an IK solver.
pub struct SolverScratch {
    pub(super) ik: IkScratch,
    pub(super) fk: ArmScratch,
    pub(super) cs: CollisionScratch,
}

impl SolverScratch {
    pub fn new(arm: &ArmModel) -> SolverScratch {
        SolverScratch {
            ik: IkScratch::new(&arm.chain),
            fk: ArmScratch::new(&arm.chain),
            cs: CollisionScratch::default(),
        }
    }
}

/// An IK solver for evaluation (REACH-style seam).
pub trait IkSolver: Sync {
    /// A self-collision-free configuration of `arm` reaching `base_from_ee`, trying `seeds` first,
    /// then random starts, `attempts` starts in all; random draws from `seed`.
    fn solve(
        &self,
        arm: &ArmModel,
        base_from_ee: &Isometry3<f64>,
        seeds: &[Vec<f64>],
        attempts: usize,
        seed: u64,
        scratch: &mut SolverScratch,
    ) -> Option<Vec<f64>>;

    /// Whether position-only IK reaches one of `positions` (E in the arm's base frame) with
    /// `starts` random starts per position, and the starts spent. A solver that cannot tell says
    /// reachable (nothing is screened out).
    fn position_reachable(
        &self,
        _arm: &ArmModel,
        _positions: &[Vector3<f64>],
        _starts: usize,
        _seed: u64,
        _scratch: &mut SolverScratch,
    ) -> (bool, u64) {
        (true, 0)
    }
}

/// Levenberg–Marquardt IK of [`crate::kinematics::ik`] with the self-collision check as the accept filter.
#[derive(Debug, Clone, PartialEq)]
pub struct LmIk {
    pub opts: IkOptions,
}

impl LmIk {
    /// Tolerances and iterations from the evaluation options.
    pub fn from_eval(o: &EvalOptions) -> LmIk {
        LmIk {
            opts: IkOptions {
                max_solutions: 1,
                max_attempts: 1,
                max_iterations: o.max_iterations,
                position_tolerance: o.position_tolerance,
                angle_tolerance: o.angle_tolerance_deg.to_radians(),
                ..IkOptions::default()
            },
        }
    }
}

impl IkSolver for LmIk {
    fn solve(
        &self,
        arm: &ArmModel,
        base_from_ee: &Isometry3<f64>,
        seeds: &[Vec<f64>],
        attempts: usize,
        seed: u64,
        s: &mut SolverScratch,
    ) -> Option<Vec<f64>> {
        if attempts == 0 {
            return None;
        }
        let opts = IkOptions {
            max_attempts: attempts,
            seed,
            ..self.opts.clone()
        };
        let seed_refs: Vec<&[f64]> = seeds.iter().map(|q| q.as_slice()).collect();
        let (fk, cs) = (&mut s.fk, &mut s.cs);
        let chain = &arm.chain;
        let coll = &arm.collision;
        let mut accept = |q: &[f64]| {
            fk_all(chain, fk, q);
            !coll.check(fk, cs)
        };
        let out = ik(
            chain,
            &mut s.ik,
            &IkTarget::Pose(*base_from_ee),
            &opts,
            &seed_refs,
            &mut accept,
        );
        out.solutions.into_iter().next().map(|s| s.q)
    }

    fn position_reachable(
        &self,
        arm: &ArmModel,
        positions: &[Vector3<f64>],
        starts: usize,
        seed: u64,
        scratch: &mut SolverScratch,
    ) -> (bool, u64) {
        screen::position_reachable(
            arm,
            positions.iter().copied(),
            &self.opts,
            starts,
            seed,
            scratch,
        )
    }
}
