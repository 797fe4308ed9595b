//! The stop token ([`mmae_core::Stop`]) of the run under way in this process, for the Python package's
//! Ctrl-C (the CLI exits instead, `io::out::install_interrupt_cleanup`). Each run takes a fresh token
//! ([`begin`]); the work captures it where it starts (a bank at its construction, an output folder at
//! its plan, a composite fit at its start), so a stopped run that is still ending in the background keeps
//! its own requested token when the next run begins.
use mmae_core::Stop;
use std::sync::Mutex;

static CURRENT: Mutex<Option<Stop>> = Mutex::new(None);

/// A fresh token for a new run, from now on the current one.
pub fn begin() -> Stop {
    let s = Stop::new();
    *CURRENT.lock().unwrap_or_else(|e| e.into_inner()) = Some(s.clone());
    s
}

/// The current run's token (a token never requested where no run has begun: the CLI's).
pub fn current() -> Stop {
    CURRENT.lock().unwrap_or_else(|e| e.into_inner()).get_or_insert_with(Stop::new).clone()
}
