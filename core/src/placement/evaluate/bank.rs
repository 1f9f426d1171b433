//! The seed bank of the evaluation's neighbour passes: solutions found for other targets of the
//! port, by the map bin and voxel of the candidate they reached, as seeds for the targets that
//! failed.

use super::candidates;
use super::{IkEvaluator, IkSolver, SolverScratch};
use crate::placement::ArmModel;
use nalgebra::Isometry3;

/// A solved target: the map bin and voxel of the candidate it reached, and the configuration.
pub(super) type Hit = Option<(Option<crate::capmap::Bin>, Option<usize>, Vec<f64>)>;

/// Solutions of the first pass by the map bin and voxel of the candidate they reached.
#[derive(Default)]
pub(super) struct SeedBank {
    pub(super) by_bin: std::collections::HashMap<crate::capmap::Bin, Vec<Vec<f64>>>,
    pub(super) by_voxel: std::collections::HashMap<usize, Vec<Vec<f64>>>,
}

const BANK_PER_KEY: usize = 4;

impl SeedBank {
    pub(super) fn add(&mut self, bin: Option<crate::capmap::Bin>, voxel: Option<usize>, q: &[f64]) {
        if let Some(b) = bin {
            let v = self.by_bin.entry(b).or_default();
            if v.len() < BANK_PER_KEY {
                v.push(q.to_vec());
            }
        }
        if let Some(c) = voxel {
            let v = self.by_voxel.entry(c).or_default();
            if v.len() < BANK_PER_KEY {
                v.push(q.to_vec());
            }
        }
    }
}

impl<S: IkSolver> IkEvaluator<S> {
    /// Second pass for a failed target: seeds from the bank.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn retry_target(
        &self,
        arm: &ArmModel,
        base_from_world: &Isometry3<f64>,
        t0_from_ee: &Isometry3<f64>,
        shift: f64,
        world_from_t0: &[Isometry3<f64>],
        bank: &SeedBank,
        seed: u64,
        scratch: &mut SolverScratch,
    ) -> (Hit, u64) {
        let o = &self.opts;
        let mut cands = candidates(arm, base_from_world, t0_from_ee, shift, world_from_t0);
        cands.sort_by_key(|c| (std::cmp::Reverse(c.count), c.compact.is_none()));
        let budget = o.neighbour_attempts as u64;
        let mut spent = 0u64;
        for (ci, c) in cands.iter().enumerate() {
            if spent >= budget {
                break;
            }
            let mut seeds: Vec<Vec<f64>> = Vec::new();
            let from_bin = c.bin.and_then(|b| bank.by_bin.get(&b));
            let from_voxel = c.compact.and_then(|v| bank.by_voxel.get(&v));
            for q in from_bin
                .into_iter()
                .flatten()
                .chain(from_voxel.into_iter().flatten())
            {
                if seeds.len() >= o.neighbour_seeds {
                    break;
                }
                if !seeds.contains(q) {
                    seeds.push(q.clone());
                }
            }
            seeds.truncate((budget - spent) as usize);
            if seeds.is_empty() {
                continue;
            }
            spent += seeds.len() as u64;
            let s = seed ^ 0x2bd5 ^ (ci as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            if let Some(q) = self
                .solver
                .solve(arm, &c.pose, &seeds, seeds.len(), s, scratch)
            {
                return (Some((c.bin, c.compact, q)), spent);
            }
        }
        (None, spent)
    }
}
