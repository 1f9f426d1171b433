//! Orientation bins of the exact objective, kept per base yaw.
//!
//! The end-effector rotation a target asks for in the arm's base frame, ᴮR_E = R_z(−ψ) · ᵂR_E,
//! depends on the base's yaw ψ only, not on its position or height. A scan of the objective over
//! many base cells of one yaw, or a pattern search moving in x and y, so needs each
//! (candidate, mount) orientation bin once per yaw. [`YawBinCache`] keeps one table of those bins
//! for each of the most recently used yaws, filled on demand (a bin is computed the first time a
//! coverage count asks for it). Tables are shared between threads; a bin written twice by two
//! threads is written with the same value, so relaxed atomics suffice.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};

/// A bin not computed yet (orientation numbers are far below it).
const UNSET: u32 = u32::MAX;

/// Memory the tables of one cache may take together (bytes).
const BUDGET_BYTES: usize = 16 << 20;

/// Yaws kept at least and at most.
const MIN_YAWS: usize = 4;
const MAX_YAWS: usize = 256;

/// One yaw's bins, indexed like the objective's (candidate, mount) rotations.
pub(crate) struct YawBins(Arc<[AtomicU32]>);

impl YawBins {
    /// The bin at `i`, computed by `compute` and kept when not known yet.
    #[inline]
    pub(crate) fn get(&self, i: usize, compute: impl FnOnce() -> u32) -> u32 {
        let slot = &self.0[i];
        let o = slot.load(Ordering::Relaxed);
        if o != UNSET {
            return o;
        }
        let o = compute();
        debug_assert_ne!(o, UNSET);
        slot.store(o, Ordering::Relaxed);
        o
    }
}

/// The bin tables of the most recently used yaws (least recently used dropped first).
pub(crate) struct YawBinCache {
    len: usize,
    capacity: usize,
    entries: Mutex<VecDeque<(u64, Arc<[AtomicU32]>)>>,
}

impl YawBinCache {
    /// A cache of tables of `len` bins each.
    pub(crate) fn new(len: usize) -> Self {
        let per_table = (len * std::mem::size_of::<AtomicU32>()).max(1);
        YawBinCache {
            len,
            capacity: (BUDGET_BYTES / per_table).clamp(MIN_YAWS, MAX_YAWS),
            entries: Mutex::new(VecDeque::new()),
        }
    }

    /// The table of `yaw` (rad, matched exactly), made empty when it is not kept.
    pub(crate) fn at(&self, yaw: f64) -> YawBins {
        let key = yaw.to_bits();
        // A poisoned lock only means another thread panicked mid-lookup; the tables stay valid.
        let mut entries = self
            .entries
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(i) = entries.iter().position(|(k, _)| *k == key) {
            let entry = entries.remove(i).expect("index from position");
            let table = entry.1.clone();
            entries.push_back(entry);
            return YawBins(table);
        }
        if entries.len() >= self.capacity {
            entries.pop_front();
        }
        let table: Arc<[AtomicU32]> = (0..self.len).map(|_| AtomicU32::new(UNSET)).collect();
        entries.push_back((key, table.clone()));
        YawBins(table)
    }

    /// Yaws the cache keeps at most.
    #[cfg(test)]
    fn capacity(&self) -> usize {
        self.capacity
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bin_is_computed_once_per_kept_yaw() {
        let cache = YawBinCache::new(8);
        let mut calls = 0;
        for _ in 0..3 {
            let t = cache.at(0.25);
            assert_eq!(
                t.get(5, || {
                    calls += 1;
                    42
                }),
                42
            );
        }
        assert_eq!(calls, 1);
        // Another yaw has its own table.
        assert_eq!(cache.at(-0.25).get(5, || 7), 7);
        assert_eq!(cache.at(0.25).get(5, || 9), 42);
    }

    #[test]
    fn the_least_recently_used_yaw_is_dropped_first() {
        let cache = YawBinCache::new(1 << 20);
        let n = cache.capacity();
        assert_eq!(n, MIN_YAWS);
        for k in 0..n {
            cache.at(k as f64).get(0, || k as u32);
        }
        // Touch yaw 0, then add one more: yaw 1 goes, yaw 0 stays.
        cache.at(0.0);
        cache.at(100.0);
        assert_eq!(cache.at(0.0).get(0, || 99), 0);
        assert_eq!(cache.at(1.0).get(0, || 99), 99);
    }
}
