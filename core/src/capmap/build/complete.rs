//! The completion phase: from each newly reached bin, damped least-squares steps into its
//! unreached neighbour bins (rounds until no new bin turns up), and the order-independent
//! collection of the new bins that seed the next round.

use super::super::boxik::{norm2, CellTarget};
use super::super::grid::{Bin, Grid};
use super::accumulate::{sample_order, Acc, NewBin};
use super::context::{Ctx, MAX_DIR_NBRS};
use super::options::Frontier;
use super::stages::run_units;
use super::BuildEvent;
use crate::kinematics::{fk_all, Frame};
use crate::linalg::MAX_DOF;
use rayon::prelude::*;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};

/// Damping of the completion phase's least-squares steps.
const LAMBDA: f64 = 1e-3;
/// A completion attempt takes another step only when the last one cut the residual's norm to
/// less than this fraction.
const CONTINUE_RATIO: f64 = 0.5;
/// Frontier seeds per work unit.
const SEED_CHUNK: usize = 256;
/// Sample ids of frontier samples (for the representative keys) have this bit set.
const FRONTIER_ID: u64 = 1 << 63;
/// Neighbour bins of a seed at most: six voxels, three rolls at each neighbour direction, two
/// rolls.
const MAX_NBRS: usize = 6 + MAX_DIR_NBRS * 3 + 2;

/// A frontier seed: a configuration that reached a new bin, and the bin.
#[derive(Clone, Copy)]
pub(super) struct Seed {
    pub(super) bin: u64,
    pub(super) q: [f32; MAX_DOF],
}

/// Counts of the completion phase over the build.
#[derive(Default)]
pub(super) struct Tally {
    /// Seeds taken so far (they number the completion's sample ids).
    pub(super) seeds: u64,
    /// Configurations evaluated by the completion.
    pub(super) samples: u64,
}

/// What the attempts from one seed share: its FK and its factored normal equations, computed
/// once a neighbour is to be attempted.
#[derive(Default)]
struct SeedStart {
    f0: Option<Frame>,
    factored: bool,
    seed_ok: bool,
}

/// Complete the map around the `queue`d seeds: rounds of IK steps from up to `round_seeds` seeds
/// each, every new bin queued as a seed, until no new bin turns up; then the attempt counts of
/// the stage are reset.
pub(super) fn complete(
    ctx: &Ctx,
    accs: &mut [Acc],
    fr: &Frontier,
    queue: &mut VecDeque<Seed>,
    done: &AtomicU64,
    progress: &(dyn Fn(BuildEvent) + Sync),
    tally: &mut Tally,
) {
    for a in accs.iter_mut() {
        a.uniform = false;
    }
    let mut round: Vec<Seed> = Vec::new();
    while !queue.is_empty() {
        let before = done.load(Ordering::Relaxed);
        let n = queue.len().min(fr.round_seeds);
        round.clear();
        round.extend(queue.drain(..n));
        let first_seed = tally.seeds;
        let units = round.len().div_ceil(SEED_CHUNK) as u64;
        run_units(ctx, accs, done, progress, units, |acc, u| {
            let a = u as usize * SEED_CHUNK;
            let b = (a + SEED_CHUNK).min(round.len());
            acc.frontier_unit(ctx, fr, &round[a..b], first_seed + a as u64);
        });
        tally.seeds += n as u64;
        tally.samples += done.load(Ordering::Relaxed) - before;
        count_attempts(ctx, accs);
        for sd in take_new_bins(ctx, accs) {
            ctx.reached[sd.bin as usize / 64].fetch_or(1 << (sd.bin % 64), Ordering::Relaxed);
            queue.push_back(sd);
        }
    }
    for t in ctx.tries {
        t.store(0, Ordering::Relaxed);
    }
}

/// Add the round's attempts to the bins' attempt counts (and clear the accumulators' lists).
fn count_attempts(ctx: &Ctx, accs: &mut [Acc]) {
    accs.par_iter_mut().for_each(|a| {
        for &b in &a.attempted {
            // Saturating (a bin may be attempted by many seeds of one round), and the same
            // whichever thread adds first.
            let _ = ctx.tries[b as usize]
                .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |t| t.checked_add(1));
        }
        a.attempted.clear();
    });
}

/// The bins of the (up to six) face-adjacent voxels of `b` at its orientation; `mirrored`: in the
/// order of their mirror images (y reversed).
#[inline]
fn voxel_neighbours(g: &Grid, b: Bin, mirrored: bool) -> ([u64; 6], usize) {
    let mut out = [0u64; 6];
    let mut m = 0;
    let c = g.voxel_coords(b.voxel);
    for a in 0..3 {
        let steps = if a == 1 && mirrored { [1, -1] } else { [-1, 1] };
        for s in steps {
            let mut cc = c;
            cc[a] += s;
            if let Some(v) = g.voxel_number(cc) {
                out[m] = g.index(Bin {
                    voxel: v,
                    orientation: b.orientation,
                });
                m += 1;
            }
        }
    }
    (out, m)
}

/// The neighbour bins of bin `b` whose face-adjacent voxels' bins are `voxels`: those, the
/// nearest lattice directions at `b`'s roll (and beside it with diagonal rolls), the two
/// adjacent rolls.
fn neighbour_bins(
    ctx: &Ctx,
    fr: &Frontier,
    b: Bin,
    voxels: ([u64; 6], usize),
) -> ([u64; MAX_NBRS], usize) {
    let g = ctx.grid;
    let rolls = g.params.rolls;
    let (vn, mut m) = voxels;
    let mut nbrs = [0u64; MAX_NBRS];
    nbrs[..m].copy_from_slice(&vn[..m]);
    let (k, r) = g.split(b.orientation);
    let nd = ctx.dir_nbrs[k as usize].len();
    for (jn, &k2) in ctx.dir_nbrs[k as usize].iter().enumerate() {
        // The bin centre's roll seen from the neighbour direction (tabled), and (diagonal
        // rolls) the rolls beside it.
        let r2 = ctx.nbr_roll[b.orientation as usize * nd + jn] as u32;
        let around = if rolls <= 2 || !fr.diagonal_rolls {
            [0, 0, 0]
        } else if ctx.mirrored() {
            // (The mirror reverses the rolls: r + 1 is the image of r − 1.)
            [0, rolls - 1, 1]
        } else {
            [0, 1, rolls - 1]
        };
        for (i, dr) in around.into_iter().enumerate() {
            if i > 0 && dr == 0 {
                continue;
            }
            nbrs[m] = g.index(Bin {
                voxel: b.voxel,
                orientation: k2 as u32 * rolls + (r2 + dr) % rolls,
            });
            m += 1;
        }
    }
    if rolls > 1 {
        let (up, down) = ((r + 1) % rolls, (r + rolls - 1) % rolls);
        for r2 in if ctx.mirrored() {
            [down, up]
        } else {
            [up, down]
        } {
            nbrs[m] = g.index(Bin {
                voxel: b.voxel,
                orientation: k * rolls + r2,
            });
            m += 1;
        }
    }
    (nbrs, m)
}

impl Acc {
    /// Frontier unit: for each seed, every neighbour bin of its bin (see [`neighbour_bins`])
    /// that was not reached before the round gets up to `iterations` damped least-squares steps
    /// from the seed's configuration towards it. Every iterate is a configuration: FK'd and
    /// counted as a sample, and recorded (as a targeted sample) when collision-free in a bin not
    /// reached before the round.
    pub(super) fn frontier_unit(&mut self, ctx: &Ctx, fr: &Frontier, seeds: &[Seed], first: u64) {
        let g = ctx.grid;
        let dof = ctx.arm.dof();
        self.unit_hits.clear();
        // The next seed's neighbour voxels (found one seed ahead) are far apart in the bitset and
        // the tries: their words are fetched while the seed before is worked on.
        let mut ahead = seeds
            .first()
            .map(|sd| voxel_neighbours(g, g.bin(sd.bin), ctx.mirrored()));
        for (i, sd) in seeds.iter().enumerate() {
            let id0 = (first + i as u64) * 64 * fr.iterations as u64;
            let b = g.bin(sd.bin);
            for j in 0..dof {
                self.q[j] = sd.q[j] as f64;
            }
            let voxels = ahead.unwrap_or_else(|| voxel_neighbours(g, b, ctx.mirrored()));
            ahead = seeds
                .get(i + 1)
                .map(|next| voxel_neighbours(g, g.bin(next.bin), ctx.mirrored()));
            if let Some((vn1, m1)) = &ahead {
                for &nb in &vn1[..*m1] {
                    ctx.prefetch(nb as usize);
                }
            }
            let (nbrs, m) = neighbour_bins(ctx, fr, b, voxels);
            self.attempt_neighbours(ctx, fr, sd, &nbrs[..m], id0);
        }
    }

    /// Attempt every neighbour bin of seed `sd` in `nbrs` that is still open; `id0` numbers the
    /// seed's samples.
    fn attempt_neighbours(&mut self, ctx: &Ctx, fr: &Frontier, sd: &Seed, nbrs: &[u64], id0: u64) {
        let g = ctx.grid;
        let dof = ctx.arm.dof();
        // The seed's FK (and factor) only once a neighbour is to be attempted: many seeds have
        // none left.
        let mut start = SeedStart::default();
        for (t, &nb) in nbrs.iter().enumerate() {
            let nbi = nb as usize;
            // (Not this thread's own counts: which thread runs which seed must not matter.)
            if ctx.was_reached(nbi) || ctx.tried_out(nbi) || self.unit_hits.contains(&nb) {
                continue;
            }
            self.attempted.push(nb);
            let target = CellTarget::new(g, &ctx.planes, g.bin(nb), ctx.dir_half, fr.aim);
            for j in 0..dof {
                self.q[j] = sd.q[j] as f64;
            }
            let id = id0 + t as u64 * fr.iterations as u64;
            self.attempt(ctx, fr, &target, nb, &mut start, id);
        }
    }

    /// Steps from the seed's configuration (in `self.q`) into neighbour bin `nb` (`target`): each
    /// iterate recorded when it lands collision-free in a bin not reached before the round;
    /// another step only while the residual shrinks fast.
    fn attempt(
        &mut self,
        ctx: &Ctx,
        fr: &Frontier,
        target: &CellTarget,
        nb: u64,
        start: &mut SeedStart,
        id: u64,
    ) {
        let (arm, g) = (ctx.arm, ctx.grid);
        let mut e = target.residual(
            start
                .f0
                .get_or_insert_with(|| fk_all(arm, &mut self.fk0, &self.q)),
        );
        for it in 0..fr.iterations {
            let ok = if it == 0 {
                self.first_step(ctx, fr, target, &e, start)
            } else {
                target.step(
                    arm,
                    &self.fk,
                    &mut self.jac,
                    &e,
                    LAMBDA,
                    &mut self.q,
                    &mut self.normal1,
                    fr.hold_limits,
                )
            };
            if !ok {
                break;
            }
            let f = fk_all(arm, &mut self.fk, &self.q);
            self.samples += 1;
            let Some(hb) = g.discretize_frame(&f) else {
                break;
            };
            let hit = g.index(hb);
            if !ctx.was_reached(hit as usize) && !ctx.coll.check(&self.fk, &mut self.cs) {
                self.record_in(ctx, &f, FRONTIER_ID | (id + it as u64), hb);
                self.unit_hits.insert(hit);
            }
            if hit == nb || it + 1 == fr.iterations {
                break;
            }
            // Another step only while the residual shrinks fast: attempts whose first step left
            // more than half the residual rarely enter the bin later (see BENCHMARKS.md).
            let e1 = target.residual(&f);
            if norm2(&e1) > CONTINUE_RATIO * CONTINUE_RATIO * norm2(&e) {
                break;
            }
            e = e1;
        }
    }

    /// The first step of an attempt, from the seed: the seed's factor (made at its first
    /// attempt) serves every neighbour's first step.
    fn first_step(
        &mut self,
        ctx: &Ctx,
        fr: &Frontier,
        target: &CellTarget,
        e: &[f64; 6],
        start: &mut SeedStart,
    ) -> bool {
        let arm = ctx.arm;
        if !start.factored {
            start.factored = true;
            start.seed_ok = self
                .normal0
                .factor(arm, &self.fk0, &mut self.jac0, target.w, LAMBDA);
        }
        start.seed_ok
            && self
                .normal0
                .step(arm, &self.jac0, target.w, e, &mut self.q, fr.hold_limits)
    }
}

/// The bins the accumulators found new in the round, each with its sample of least key, in the
/// order of [`Ctx::seed_key`] (bin order unless the draws are mirrored), as seeds (empties the
/// accumulators' lists). Each thread sorts its own list, then the sorted lists are merged.
pub(super) fn take_new_bins(ctx: &Ctx, accs: &mut [Acc]) -> Vec<Seed> {
    let lists: Vec<Vec<(u64, NewBin)>> = accs
        .par_iter_mut()
        .map(|a| {
            // Moved out, not drained: a drain visits every bucket, and the table keeps the
            // capacity of the uniform stage (millions of bins) through thousands of rounds of a
            // few thousand.
            let mut v: Vec<(u64, NewBin)> = std::mem::take(&mut a.new_bins)
                .into_iter()
                .map(|(bin, n)| (ctx.seed_key(bin), n))
                .collect();
            a.new_bins.reserve(v.len().min(1 << 16));
            v.sort_unstable_by(new_bin_order);
            v
        })
        .collect();
    let mut all = lists.into_iter().reduce(merge_sorted).unwrap_or_default();
    // Sorted, so the first entry of a bin is its sample of least key.
    all.dedup_by_key(|e| e.0);
    all.into_iter()
        .map(|(key, n)| Seed {
            bin: ctx.seed_bin(key),
            q: n.q.map(|v| v as f32),
        })
        .collect()
}

/// New-bin entries by bin, then by sample ([`sample_order`]).
fn new_bin_order(a: &(u64, NewBin), b: &(u64, NewBin)) -> std::cmp::Ordering {
    a.0.cmp(&b.0)
        .then_with(|| sample_order(a.1.key, &a.1.q, b.1.key, &b.1.q))
}

/// The merge of two lists sorted by [`new_bin_order`].
fn merge_sorted(a: Vec<(u64, NewBin)>, b: Vec<(u64, NewBin)>) -> Vec<(u64, NewBin)> {
    let mut m = Vec::with_capacity(a.len() + b.len());
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if new_bin_order(&a[i], &b[j]).is_le() {
            m.push(a[i]);
            i += 1;
        } else {
            m.push(b[j]);
            j += 1;
        }
    }
    m.extend_from_slice(&a[i..]);
    m.extend_from_slice(&b[j..]);
    m
}
