//! Coverage feedback from SanitizerCoverage's inline 8-bit counters, on stable Rust.
//!
//! Built with `-C passes=sancov-module -C llvm-args=-sanitizer-coverage-level=3
//! -C llvm-args=-sanitizer-coverage-inline-8bit-counters` (see `fuzz/README.md`), every compiled
//! module of the workspace and its dependencies gets one counter per edge, and registers its counter
//! array by calling [`__sanitizer_cov_8bit_counters_init`] before `main`. The engine reads the
//! counters after each input, keeps inputs that hit an edge, or a hit-count bucket of one, never
//! seen before, and clears them. Built without those flags nothing registers: [`edges`] is 0 and the
//! engine falls back to the outcome of each input as its feedback.

use std::sync::atomic::{AtomicU8, AtomicUsize, Ordering};

const MAX_REGIONS: usize = 1 << 14;
static STARTS: [AtomicUsize; MAX_REGIONS] = [const { AtomicUsize::new(0) }; MAX_REGIONS];
static LENS: [AtomicUsize; MAX_REGIONS] = [const { AtomicUsize::new(0) }; MAX_REGIONS];
static REGIONS: AtomicUsize = AtomicUsize::new(0);

/// Called by each instrumented module's constructor with its counter array.
///
/// # Safety
/// `start..stop` must be a counter array that stays valid for the whole process (as the
/// instrumentation's are: static sections).
#[no_mangle]
pub unsafe extern "C" fn __sanitizer_cov_8bit_counters_init(start: *mut u8, stop: *mut u8) {
    let len = (stop as usize).saturating_sub(start as usize);
    if len == 0 {
        return;
    }
    let i = REGIONS.fetch_add(1, Ordering::Relaxed);
    if i < MAX_REGIONS {
        STARTS[i].store(start as usize, Ordering::Relaxed);
        LENS[i].store(len, Ordering::Relaxed);
    }
}

fn regions() -> impl Iterator<Item = &'static [AtomicU8]> {
    let n = REGIONS.load(Ordering::Relaxed).min(MAX_REGIONS);
    (0..n).map(|i| {
        let (start, len) = (
            STARTS[i].load(Ordering::Relaxed),
            LENS[i].load(Ordering::Relaxed),
        );
        // SAFETY: the instrumentation registered `start..start + len` as a static counter array;
        // instrumented code bumps those bytes from any thread, so they are read as atomics.
        unsafe { std::slice::from_raw_parts(start as *const AtomicU8, len) }
    })
}

/// Counters (edges) registered: 0 in a build without coverage instrumentation.
pub fn edges() -> usize {
    regions().map(<[AtomicU8]>::len).sum()
}

/// A hit count's bucket bit (1, 2, 3, 4-7, 8-15, 16-31, 32-127, 128+), as AFL and libFuzzer do.
fn bucket(c: u8) -> u8 {
    match c {
        0 => 0,
        1 => 1,
        2 => 2,
        3 => 4,
        4..=7 => 8,
        8..=15 => 16,
        16..=31 => 32,
        32..=127 => 64,
        _ => 128,
    }
}

/// The edge buckets seen so far.
#[derive(Debug, Default)]
pub struct Seen {
    bits: Vec<u8>,
    /// Edges hit at least once.
    pub hit: usize,
}

impl Seen {
    /// Fold the counters of the last input in (clearing them); the number of new buckets.
    pub fn update(&mut self) -> usize {
        let total = edges();
        if self.bits.len() < total {
            self.bits.resize(total, 0);
        }
        let mut new = 0;
        let mut k = 0;
        for region in regions() {
            for c in region {
                let v = c.load(Ordering::Relaxed);
                if v != 0 {
                    c.store(0, Ordering::Relaxed);
                    let b = bucket(v);
                    let seen = &mut self.bits[k];
                    if *seen & b == 0 {
                        if *seen == 0 {
                            self.hit += 1;
                        }
                        *seen |= b;
                        new += 1;
                    }
                }
                k += 1;
            }
        }
        new
    }
}

/// Clear every counter (before a run that should count from zero).
pub fn clear() {
    for region in regions() {
        for c in region {
            c.store(0, Ordering::Relaxed);
        }
    }
}
