//! [`Stop`]: a request to end a run early, made by whoever started it (a Ctrl-C handler, a deadline, a
//! binding's interrupt) and read by the work between its blocks.
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A stop token: cheap to clone, every clone the same request. A new token is not requested; once
/// requested it stays so (make a new one for the next run, so that a stopped run still ending in the
/// background is never un-stopped).
///
/// Read by [`crate::bank::Bank::process`] between blocks ([`crate::bank::Bank::set_stop`]); the callers of
/// the pure likelihood functions check it between passes.
///
/// ```
/// let stop = mmae_core::Stop::new();
/// let seen_by_the_work = stop.clone();
/// assert!(!seen_by_the_work.is_requested());
/// stop.request();
/// assert!(seen_by_the_work.is_requested());
/// ```
#[derive(Debug, Clone, Default)]
pub struct Stop(Arc<AtomicBool>);

impl Stop {
    /// A token not (yet) requested.
    pub fn new() -> Stop {
        Stop::default()
    }

    /// Asks the work holding a clone of this token to stop.
    pub fn request(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// Whether a stop has been asked for.
    pub fn is_requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}
