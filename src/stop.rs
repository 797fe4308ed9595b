//! A request to stop the work under way, from a caller in the same process (the Python package's Ctrl-C:
//! the CLI exits instead, `io::out::install_interrupt_cleanup`). The banks check it between blocks
//! (`bank::Bank::process`) and the outputs before each file (`io::out::OutDir::file`), so a stopped run ends
//! at its next bank block and writes nothing more. Work outside the banks (a composite model's ML fit, its
//! Monte Carlo) does not check it: it runs to its next bank or file.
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
