//! The bounded allocator of every binary that links this crate: it counts the bytes live and, while
//! a fuzz input runs ([`arm`]), treats a request that would take more than [`LIMIT`] bytes in all as
//! a failure of that input. Rust cannot unwind out of an allocator, so the failure is reported on
//! standard error and the process aborts; the input is already in the in-flight file of the
//! engine (`engine::InFlight`), where the supervising driver finds it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The most one input may have allocated at once: 1 GiB.
pub const LIMIT: usize = 1 << 30;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static ARMED: AtomicBool = AtomicBool::new(false);
static BASE: AtomicUsize = AtomicUsize::new(0);

/// [`System`] with the accounting above.
pub struct Bounded;

#[global_allocator]
static GLOBAL: Bounded = Bounded;

fn grow(size: usize) {
    let live = LIVE.fetch_add(size, Ordering::Relaxed).saturating_add(size);
    PEAK.fetch_max(live, Ordering::Relaxed);
    if ARMED.load(Ordering::Relaxed) {
        let used = live.saturating_sub(BASE.load(Ordering::Relaxed));
        if size > LIMIT || used > LIMIT {
            ARMED.store(false, Ordering::Relaxed);
            // No allocation on this path: the format arguments are integers.
            eprintln!(
                "trocar-fuzz: FAILURE alloc: a request of {size} bytes makes {used} bytes live, over the limit of {LIMIT}"
            );
            std::process::abort();
        }
    }
}

fn shrink(size: usize) {
    LIVE.fetch_sub(size, Ordering::Relaxed);
}

// SAFETY: every method forwards to `System` with the caller's layout and pointer unchanged; the
// accounting only reads and writes atomics.
unsafe impl GlobalAlloc for Bounded {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        grow(layout.size());
        // SAFETY: the caller's contract for `alloc` is passed on unchanged.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        grow(layout.size());
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        shrink(layout.size());
        // SAFETY: `ptr` was allocated by `System` with `layout` (every allocation goes through here).
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > layout.size() {
            grow(new_size - layout.size());
        } else {
            shrink(layout.size() - new_size);
        }
        // SAFETY: as for `dealloc`; `new_size` is the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Start counting one input: the bytes live now are its base, and its peak starts there.
pub fn arm() {
    let live = LIVE.load(Ordering::Relaxed);
    BASE.store(live, Ordering::Relaxed);
    PEAK.store(live, Ordering::Relaxed);
    ARMED.store(true, Ordering::Relaxed);
}

/// Stop counting; returns the most bytes the input had allocated at once (above its base).
pub fn disarm() -> usize {
    ARMED.store(false, Ordering::Relaxed);
    PEAK.load(Ordering::Relaxed)
        .saturating_sub(BASE.load(Ordering::Relaxed))
}
