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
    /// Steps along the self-motion from a converged but colliding solution (0: none).
    pub self_motion_steps: usize,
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
            self_motion_steps: o.self_motion_steps,
        }
    }
}

/// Joint-space step of the self-motion walk (rad along the unit null direction).
const SELF_MOTION_STEP: f64 = 0.25;

impl LmIk {
    /// A self-collision-free solution of `base_from_ee` from `seeds` and random starts (`opts`),
    /// and, when `keep_colliding` and there is none, the first converged solution that collided.
    fn free_ik(
        arm: &ArmModel,
        base_from_ee: &Isometry3<f64>,
        opts: &IkOptions,
        seeds: &[&[f64]],
        keep_colliding: bool,
        s: &mut SolverScratch,
    ) -> (Option<Vec<f64>>, Option<Vec<f64>>) {
        let (fk, cs) = (&mut s.fk, &mut s.cs);
        let (chain, coll) = (&arm.chain, &arm.collision);
        let mut colliding: Option<Vec<f64>> = None;
        let mut accept = |q: &[f64]| {
            fk_all(chain, fk, q);
            let free = !coll.check(fk, cs);
            if !free && keep_colliding && colliding.is_none() {
                colliding = Some(q.to_vec());
            }
            free
        };
        let out = ik(
            chain,
            &mut s.ik,
            &IkTarget::Pose(*base_from_ee),
            opts,
            seeds,
            &mut accept,
        );
        let free = out.solutions.into_iter().next().map(|sol| sol.q);
        (free, colliding)
    }

    /// Whether [`Self::self_motion_walk`] can run on `arm`: a redundant arm and a step budget.
    fn walks(&self, arm: &ArmModel) -> bool {
        arm.chain.dof() > 6 && self.self_motion_steps > 0
    }

    /// From a converged but colliding solution `q` (the first the starts found), steps along the
    /// arm's self-motion (the Jacobian's null direction) re-converged by LM, until one clears the
    /// self-collision check.
    fn self_motion_walk(
        &self,
        arm: &ArmModel,
        base_from_ee: &Isometry3<f64>,
        q: &[f64],
        seed: u64,
        s: &mut SolverScratch,
    ) -> Option<Vec<f64>> {
        let chain = &arm.chain;
        let n = chain.dof();
        fk_all(chain, &mut s.fk, q);
        let mut jac = nalgebra::Matrix6xX::zeros(n);
        crate::kinematics::jacobian(chain, &s.fk, &mut jac);
        let eig = nalgebra::SymmetricEigen::new(jac.transpose() * &jac);
        let v = eig.eigenvectors.column(eig.eigenvalues.imin()).into_owned();
        let opts = IkOptions {
            max_attempts: 1,
            seed,
            ..self.opts.clone()
        };
        (0..self.self_motion_steps).find_map(|k| {
            // ±0.25, ±0.5, ... rad along the unit null direction.
            let step = SELF_MOTION_STEP * (k / 2 + 1) as f64 * if k % 2 == 0 { 1.0 } else { -1.0 };
            let q0: Vec<f64> = (0..n)
                .map(|i| (q[i] + step * v[i]).clamp(chain.lower[i], chain.upper[i]))
                .collect();
            Self::free_ik(arm, base_from_ee, &opts, &[q0.as_slice()], false, s).0
        })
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
        let seed_refs: Vec<&[f64]> = seeds.iter().map(std::vec::Vec::as_slice).collect();
        let walks = self.walks(arm);
        match Self::free_ik(arm, base_from_ee, &opts, &seed_refs, walks, s) {
            (Some(q), _) => Some(q),
            (None, Some(q)) => self.self_motion_walk(arm, base_from_ee, &q, seed, s),
            (None, None) => None,
        }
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
