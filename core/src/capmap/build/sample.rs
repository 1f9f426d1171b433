//! The uniform samplers: independent random draws, and stratified passes of a joint grid walked
//! depth-first (one joint transform per sample; a collision at joint `l` rejects the subtree of
//! the joints above it).

use super::accumulate::Acc;
use super::context::Ctx;
use crate::kinematics::{fk_all, fk_finish, fk_joint, ArmChain};
use rand::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Samples per work unit of the random sampler.
pub(super) const CHUNK: u64 = 1 << 16;

pub(super) fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

#[inline]
fn unit_f64(rng: &mut Xoshiro256PlusPlus) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Points per joint of a stratified pass of about `target` samples (in proportion to the ranges).
pub(super) fn stratified_counts(arm: &ArmChain, target: u64) -> Vec<usize> {
    let ranges: Vec<f64> = (0..arm.dof())
        .map(|j| (arm.upper[j] - arm.lower[j]).max(0.0))
        .collect();
    let active: Vec<f64> = ranges.iter().copied().filter(|&r| r > 1e-12).collect();
    if active.is_empty() {
        return vec![1; arm.dof()];
    }
    let prod: f64 = active.iter().product();
    let c = (target as f64 / prod).powf(1.0 / active.len() as f64);
    ranges
        .iter()
        .map(|&r| {
            if r > 1e-12 {
                ((r * c).round() as usize).max(1)
            } else {
                1
            }
        })
        .collect()
}

impl Acc {
    /// Random unit: samples `unit * CHUNK ..` up to `end`, each drawn from the seed and its unit.
    pub(super) fn random_unit(&mut self, ctx: &Ctx, unit: u64, end: u64) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(splitmix(ctx.seed ^ splitmix(unit)));
        let start = unit * CHUNK;
        let stop = ((unit + 1) * CHUNK).min(end);
        let arm = ctx.arm;
        for id in start..stop {
            for j in 0..arm.dof() {
                self.q[j] = ctx.draw.at(arm, j, unit_f64(&mut rng));
            }
            let f = fk_all(arm, &mut self.fk, &self.q);
            self.samples += 1;
            if ctx.coll.check(&self.fk, &mut self.cs) {
                continue;
            }
            self.record(ctx, &f, id);
        }
    }

    /// Stratified unit: pass `unit / n0`, first joint at grid value `unit % n0`.
    pub(super) fn stratified_unit(&mut self, ctx: &Ctx, unit: u64) {
        let n0 = ctx.n[0] as u64;
        let (pass, i0) = (unit / n0, (unit % n0) as usize);
        let arm = ctx.arm;
        self.tabulate_pass(ctx, pass);
        let id0 = pass * ctx.pass + i0 as u64 * ctx.subtree[0];
        let (q, s, c) = self.sc[0][i0];
        self.q[0] = q;
        fk_joint(arm, &mut self.fk, 0, q, s, c);
        if ctx.coll.check_level(&self.fk, &mut self.cs, 0) {
            self.samples += ctx.subtree[0];
            return;
        }
        if arm.dof() == 1 {
            self.leaf(ctx, id0);
        } else {
            self.dfs(ctx, 1, id0);
        }
    }

    /// Every joint's grid values of pass `pass` (shifted by an offset drawn from the seed and the
    /// pass only), with their sines and cosines.
    fn tabulate_pass(&mut self, ctx: &Ctx, pass: u64) {
        let arm = ctx.arm;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(splitmix(ctx.seed ^ splitmix(!pass)));
        for j in 0..arm.dof() {
            let shift = unit_f64(&mut rng);
            let n = ctx.n[j];
            let (lower, upper) = (ctx.draw.lower[j], ctx.draw.upper[j]);
            let step = (upper - lower) / n as f64;
            self.sc[j].clear();
            for t in 0..n {
                let q = ctx.draw.to_arm(arm, j, lower + (t as f64 + shift) * step);
                let (s, c) = q.sin_cos();
                self.sc[j].push((q, s, c));
            }
        }
    }

    fn dfs(&mut self, ctx: &Ctx, level: usize, id: u64) {
        let last = ctx.arm.dof() - 1;
        for t in 0..ctx.n[level] {
            let (q, s, c) = self.sc[level][t];
            self.q[level] = q;
            fk_joint(ctx.arm, &mut self.fk, level, q, s, c);
            let sub = id + t as u64 * ctx.subtree[level];
            if ctx.coll.check_level(&self.fk, &mut self.cs, level) {
                self.samples += ctx.subtree[level];
                continue;
            }
            if level == last {
                self.leaf(ctx, sub);
            } else {
                self.dfs(ctx, level + 1, sub);
            }
        }
    }

    #[inline(always)]
    fn leaf(&mut self, ctx: &Ctx, id: u64) {
        self.samples += 1;
        let f = fk_finish(ctx.arm, &mut self.fk);
        self.record(ctx, &f, id);
    }
}
