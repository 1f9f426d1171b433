//! A cancellation token for long computations: the caller keeps a clone and sets it; the planner's
//! loops check it and return early with what they have.
//!
//! ```
//! use trocar::cancel::Cancel;
//! let token = Cancel::new();
//! let seen_by_planner = token.clone();
//! assert!(!seen_by_planner.is_set());
//! token.set();
//! assert!(seen_by_planner.is_set());
//! assert!(!Cancel::default().is_set()); // the default never cancels
//! ```

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Shared flag; [`Cancel::default`] is a token nobody can set. Options structs carry one
/// (skipped in YAML/JSON, and equal to any other token so options compare by their values).
#[derive(Debug, Clone, Default)]
pub struct Cancel(Option<Arc<AtomicBool>>);

impl Cancel {
    /// A token that [`Cancel::set`] on any clone cancels.
    pub fn new() -> Cancel {
        Cancel(Some(Arc::new(AtomicBool::new(false))))
    }

    /// Ask the computations holding a clone to stop.
    pub fn set(&self) {
        if let Some(f) = &self.0 {
            f.store(true, Ordering::SeqCst);
        }
    }

    /// Whether the computation should stop.
    #[inline]
    pub fn is_set(&self) -> bool {
        self.0.as_ref().is_some_and(|f| f.load(Ordering::Relaxed))
    }
}

impl PartialEq for Cancel {
    fn eq(&self, _: &Cancel) -> bool {
        true
    }
}
