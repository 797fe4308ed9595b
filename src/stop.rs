//! A request to stop the work under way, from a caller in the same process (the Python package's Ctrl-C:
//! the CLI exits instead, `io::out::install_interrupt_cleanup`). The banks check it between blocks
//! (`bank::Bank::process`), a composite model's exact likelihood before each pass
//! (`bank::composite::filter::log_likelihood_fast`) and Whittle's (`stats::periodogram::Periodogram::whittle`):
//! NaN, the worst value to every fit, so an ML fit, a screen or a Monte Carlo draw runs out in microseconds
//! a pass, and the outputs before each file
//! (`io::out::OutDir::file`), so a stopped run ends within a bank block or a likelihood pass and writes
//! nothing more.
use std::sync::atomic::{AtomicBool, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);

/// Asks the work under way to stop.
pub fn request() {
    STOP.store(true, Ordering::SeqCst);
}

/// Withdraws the request (before a new run).
pub fn clear() {
    STOP.store(false, Ordering::SeqCst);
}

pub fn requested() -> bool {
    STOP.load(Ordering::Relaxed)
}
