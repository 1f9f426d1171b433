//! The stages of a build: each draws uniform samples up to the next checkpoint, then (with a
//! completion phase) completes the map around the new bins; checkpoints that double the
//! configurations evaluated until the reachable-bin count converges.

use super::super::map::ConvergencePoint;
use super::accumulate::{reached_word, union_counts, Acc};
use super::complete::{complete, take_new_bins, Seed, Tally};
use super::context::Ctx;
use super::options::{BuildOptions, Sampler};
use super::sample::CHUNK;
use super::BuildEvent;
use rayon::prelude::*;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// What the sampling of a build found, besides the accumulators.
pub(super) struct Sampled {
    pub(super) curve: Vec<ConvergencePoint>,
    pub(super) converged: bool,
    /// Samples at which the completion phase started (None: it did not run).
    pub(super) frontier_from: Option<u64>,
    pub(super) uniform_samples: u64,
    pub(super) completion: Tally,
}

/// When the stages end, in work units of the initial sampler (stratified: passes; random:
/// samples).
struct Schedule {
    unit_samples: u64,
    first: u64,
    /// An explicit sample count, in units.
    explicit: Option<u64>,
    max_units: u64,
}

impl Schedule {
    fn new(ctx: &Ctx, opts: &BuildOptions) -> Schedule {
        let pass = ctx.pass;
        let (unit_samples, first, explicit) = match opts.sampler {
            Sampler::Stratified => (pass, 1u64, opts.samples.map(|s| s.div_ceil(pass).max(1))),
            Sampler::Random => (1, opts.first_checkpoint, opts.samples),
        };
        let max_units = (opts.max_samples / unit_samples).max(first);
        Schedule {
            unit_samples,
            first,
            explicit,
            max_units,
        }
    }

    /// The end of the first stage.
    fn first_end(&self) -> u64 {
        match self.explicit {
            Some(e) => self.first.min(e),
            None => self.first,
        }
    }

    /// The end of the stage after one that ended at `at` with `growth` and `total`
    /// configurations evaluated so far; None: stop (`converged` set when the growth fell below
    /// the threshold).
    fn next_end(
        &self,
        at: u64,
        growth: Option<f64>,
        total: u64,
        threshold: f64,
        converged: &mut bool,
    ) -> Option<u64> {
        match self.explicit {
            Some(e) => (at < e).then(|| (at * 2).min(e)),
            None => {
                if growth.is_some_and(|g| g < threshold) {
                    *converged = true;
                    return None;
                }
                if at >= self.max_units {
                    return None;
                }
                // Double the total: as many new uniform samples as all configurations so far
                // (their completion adds more, so a stage at least doubles the count).
                Some((at + total.div_ceil(self.unit_samples).max(at)).min(self.max_units))
            }
        }
    }
}

/// Sample until the build stops (an explicit count, convergence, or the sample limit).
pub(super) fn sample(
    ctx: &Ctx,
    accs: &mut [Acc],
    opts: &BuildOptions,
    progress: &(dyn Fn(BuildEvent) + Sync),
    t0: Instant,
) -> Sampled {
    let schedule = Schedule::new(ctx, opts);
    let done = AtomicU64::new(0);
    let mut out = Sampled {
        curve: Vec::new(),
        converged: false,
        frontier_from: None,
        uniform_samples: 0,
        completion: Tally::default(),
    };
    let mut queue: VecDeque<Seed> = VecDeque::new();
    let mut at = 0u64; // work units of the initial sampler done
    let mut next = schedule.first_end();
    loop {
        progress(BuildEvent::Stage {
            from: at * schedule.unit_samples,
            to: next * schedule.unit_samples,
        });
        out.uniform_samples += uniform_stage(ctx, accs, opts, &done, progress, (at, next));
        at = next;
        if let Some(fr) = &opts.frontier {
            mark_reached(accs, ctx.reached);
            // Seeds in the order of `Ctx::seed_key` (fixed by the bins alone; bin order, local in
            // memory, unless the draws are mirrored).
            queue.extend(take_new_bins(ctx, accs));
            if at * schedule.unit_samples >= fr.after {
                out.frontier_from
                    .get_or_insert(done.load(Ordering::Relaxed));
                complete(
                    ctx,
                    accs,
                    fr,
                    &mut queue,
                    &done,
                    progress,
                    &mut out.completion,
                );
            }
        }
        let growth = checkpoint(accs, &done, &mut out, progress, t0);
        let total = done.load(Ordering::Relaxed);
        match schedule.next_end(at, growth, total, opts.growth_threshold, &mut out.converged) {
            Some(n) => next = n,
            None => break,
        }
    }
    out
}

/// The uniform samples of work units `at .. next` (of the initial sampler); returns how many.
fn uniform_stage(
    ctx: &Ctx,
    accs: &mut [Acc],
    opts: &BuildOptions,
    done: &AtomicU64,
    progress: &(dyn Fn(BuildEvent) + Sync),
    (at, next): (u64, u64),
) -> u64 {
    // With a completion phase, every new bin's sample of least key becomes a seed.
    if opts.frontier.is_some() && at > 0 {
        mark_reached(accs, ctx.reached);
    }
    for a in accs.iter_mut() {
        a.collect = opts.frontier.is_some();
        a.uniform = true;
    }
    // Work units of this stage: stratified = (pass, first-joint value); random = chunks.
    let (u0, u1) = match opts.sampler {
        Sampler::Stratified => (at * ctx.n[0] as u64, next * ctx.n[0] as u64),
        Sampler::Random => (at / CHUNK, next.div_ceil(CHUNK)),
    };
    let before = done.load(Ordering::Relaxed);
    run_units(ctx, accs, done, progress, u1 - u0, |acc, u| {
        match opts.sampler {
            Sampler::Stratified => acc.stratified_unit(ctx, u0 + u),
            Sampler::Random => acc.random_unit(ctx, u0 + u, next),
        }
    });
    done.load(Ordering::Relaxed) - before
}

/// A checkpoint: the convergence curve's new point, reported; returns its growth over the last.
fn checkpoint(
    accs: &[Acc],
    done: &AtomicU64,
    out: &mut Sampled,
    progress: &(dyn Fn(BuildEvent) + Sync),
    t0: Instant,
) -> Option<f64> {
    let (bins, voxels) = union_counts(accs);
    let point = ConvergencePoint {
        samples: done.load(Ordering::Relaxed),
        uniform_samples: out.uniform_samples,
        reachable_bins: bins,
        reachable_voxels: voxels,
        seconds: t0.elapsed().as_secs_f64(),
    };
    let growth = out
        .curve
        .last()
        .map(|p| (bins as f64 - p.reachable_bins as f64) / (p.reachable_bins.max(1)) as f64);
    out.curve.push(point);
    progress(BuildEvent::Checkpoint { point, growth });
    growth
}

/// Run work units `0..units` on the accumulators (one rayon task each, units handed out by an
/// atomic counter), flushing each unit's pending samples and reporting progress.
pub(super) fn run_units<F>(
    ctx: &Ctx,
    accs: &mut [Acc],
    done: &AtomicU64,
    progress: &(dyn Fn(BuildEvent) + Sync),
    units: u64,
    work: F,
) where
    F: Fn(&mut Acc, u64) + Sync,
{
    let counter = AtomicU64::new(0);
    rayon::scope(|s| {
        for acc in accs.iter_mut() {
            let (counter, work) = (&counter, &work);
            s.spawn(move |_| loop {
                let u = counter.fetch_add(1, Ordering::Relaxed);
                if u >= units {
                    break;
                }
                let before = acc.samples;
                work(acc, u);
                acc.flush(ctx);
                let n = acc.samples - before;
                let total = done.fetch_add(n, Ordering::Relaxed) + n;
                progress(BuildEvent::Progress { samples: total });
            });
        }
    });
}

/// Set `reached` to the union of the accumulators' reached bins.
fn mark_reached(accs: &[Acc], reached: &[AtomicU64]) {
    reached
        .par_iter()
        .enumerate()
        .for_each(|(w, r)| r.store(reached_word(accs, w), Ordering::Relaxed));
}
