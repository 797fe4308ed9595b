//! The context of one run: its stop token ([`mmae_core::Stop`]), where its progress goes (stderr, or a
//! caller-given channel of [`Event`]s) and whether it prints notes. A caller builds a [`Run`] and runs the
//! command's function inside it ([`Run::run`]); everything the work starts reads its own run's context, so
//! two runs in one process (two Python threads) never stop, silence or report for each other.
//!
//! How the context reaches the work: [`Run::run`] runs the function on a rayon pool of the run's own, whose
//! threads hold the context from their start (and are joined before it returns), so the banks, ML fits and evidence sampling that capture it
//! (in their parallel tasks too) find it on whichever worker runs them. Decision: a context threaded
//! through every call would touch every bank, fit and reader signature for three values they only pass on;
//! a per-run pool costs one pool's start (about a millisecond) per run. Work run outside any [`Run`] (a
//! test calling a pipeline function directly) gets a never-requested token, stderr and notes on.
use crate::progress::Event;
use mmae_core::Stop;
use std::cell::RefCell;
use std::sync::mpsc::Sender;
use std::sync::Arc;

/// One run's stop token, progress sink and quietness.
#[derive(Debug, Clone, Default)]
pub struct Run {
    stop: Stop,
    sink: Option<Sender<Event>>,
    quiet: bool,
    /// Warnings kept in the result only, not printed (the Python package's `quiet`).
    warnings_kept: bool,
    /// Threads of the run's pool ([`Run::run`]); None: rayon's default (the machine's cores).
    threads: Option<usize>,
}

thread_local! {
    static CURRENT: RefCell<Option<Arc<Run>>> = const { RefCell::new(None) };
}

/// The process's run, for threads that have none of their own ([`Run::run_here`]: the CLI's one run, whose
/// parallel work goes to rayon's global pool).
static PROCESS: std::sync::Mutex<Option<Arc<Run>>> = std::sync::Mutex::new(None);

/// Stack of the run's threads \[bytes\]: as deep as the CLI's main thread needs at most (the composite
/// model search's recursion and the GPU driver's calls).
const STACK: usize = 64 << 20;

impl Run {
    /// A run with a fresh stop token, its progress on stderr and its notes printed.
    pub fn new() -> Run {
        Run::default()
    }

    /// `quiet`: no progress and no notes (`--quiet`).
    pub fn quiet(mut self, quiet: bool) -> Run {
        self.quiet = quiet;
        self
    }

    /// `kept`: the run's warnings go into its result (summary.json's `warnings`) only, not to stderr. The CLI
    /// prints them even with `--quiet`; a library caller reads them from the result.
    pub fn keep_warnings(mut self, kept: bool) -> Run {
        self.warnings_kept = kept;
        self
    }

    /// [`Run::run`]'s pool holds `n` threads (several runs at once share the cores: a fleet's recordings).
    pub fn threads(mut self, n: usize) -> Run {
        self.threads = Some(n.max(1));
        self
    }

    /// The run stops when `stop` is requested (a token shared with other runs: a fleet's recordings, each a
    /// run of its own, all end on the fleet's one stop).
    pub fn stop_with(mut self, stop: Stop) -> Run {
        self.stop = stop;
        self
    }

    /// The progress of the run's stages to `sink` as [`Event`]s (at most every
    /// [`crate::progress::SINK_EVERY_S`] a stage, and its end) instead of stderr.
    pub fn progress_to(mut self, sink: Sender<Event>) -> Run {
        self.sink = Some(sink);
        self
    }

    /// The run's stop token: [`Stop::request`] on a clone ends the work at its next bank block or
    /// likelihood pass; no output file is written after it.
    pub fn stop_token(&self) -> Stop {
        self.stop.clone()
    }

    /// `f` on this thread as the process's one run: every thread without a run of its own (rayon's global
    /// pool) sees this one. For a process that runs one command, the CLI: its work runs on the main thread
    /// and the global pool, as a program without runs would. Two runs at once in one process need
    /// [`Run::run`].
    pub fn run_here<T>(self, f: impl FnOnce() -> T) -> T {
        *PROCESS.lock().unwrap_or_else(|e| e.into_inner()) = Some(Arc::new(self));
        let out = f();
        *PROCESS.lock().unwrap_or_else(|e| e.into_inner()) = None;
        out
    }

    /// `f` inside this run: on a rayon pool of its own whose threads all see the run's context. The pool's
    /// threads are scoped: every one has ended when this returns, so nothing of the run (a GPU adapter a
    /// worker opened, its thread-locals) outlives it into the next run or the process's exit.
    pub fn run<T: Send>(self, f: impl FnOnce() -> T + Send) -> T {
        let ctx = Arc::new(self);
        let mut f = Some(f);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(ctx.threads.unwrap_or(0))
            .thread_name(|i| format!("mmae-{i}"))
            .stack_size(STACK)
            .build_scoped(
                |thread| {
                    CURRENT.with(|c| *c.borrow_mut() = Some(ctx.clone()));
                    thread.run();
                    CURRENT.with(|c| *c.borrow_mut() = None);
                },
                |pool| pool.install(|| (f.take().expect("run once"))()),
            );
        match pool {
            Ok(out) => out,
            // no threads to be had: this thread alone holds the context (rayon's tasks run on its global pool)
            Err(_) => {
                let old = CURRENT.with(|c| c.borrow_mut().replace(ctx));
                let out = (f.take().expect("not run"))();
                CURRENT.with(|c| *c.borrow_mut() = old);
                out
            }
        }
    }
}

fn with<T>(f: impl FnOnce(Option<&Run>) -> T) -> T {
    CURRENT.with(|c| match c.borrow().as_deref() {
        Some(r) => f(Some(r)),
        None => {
            let process = PROCESS.lock().unwrap_or_else(|e| e.into_inner()).clone();
            f(process.as_deref())
        }
    })
}

/// The stop token of the run this thread works for (captured where work starts: a bank at its
/// construction, an output folder at its plan, a composite fit at its start).
pub fn stop() -> Stop {
    with(|r| r.map(|r| r.stop.clone()).unwrap_or_default())
}

/// Where this thread's run sends its progress, if not to stderr.
pub(crate) fn sink() -> Option<Sender<Event>> {
    with(|r| r.and_then(|r| r.sink.clone()))
}

/// Whether this thread's run prints no progress and no notes.
pub fn quiet() -> bool {
    with(|r| r.is_some_and(|r| r.quiet))
}

/// Whether this thread's run prints its warnings on stderr ([`Run::keep_warnings`]).
pub fn prints_warnings() -> bool {
    with(|r| r.is_none_or(|r| !r.warnings_kept))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    #[test]
    fn every_worker_of_a_run_sees_its_own_context_and_no_other() {
        let a = Run::new().quiet(true);
        let stop_a = a.stop_token();
        stop_a.request();
        let b = Run::new();
        let seen_a: Vec<(bool, bool)> = a.run(|| (0..64).into_par_iter().map(|_| (stop().is_requested(), quiet())).collect());
        let seen_b: Vec<(bool, bool)> = b.run(|| (0..64).into_par_iter().map(|_| (stop().is_requested(), quiet())).collect());
        assert!(seen_a.iter().all(|&s| s == (true, true)), "{seen_a:?}");
        assert!(seen_b.iter().all(|&s| s == (false, false)), "{seen_b:?}");
        // outside any run: the defaults
        assert!(!stop().is_requested() && !quiet() && sink().is_none());
        // the process's run (the CLI's) reaches rayon's global pool, and ends with its function (in this
        // test, not one of its own: no other test may see it)
        let seen: Vec<bool> = Run::new().quiet(true).run_here(|| (0..64).into_par_iter().map(|_| quiet()).collect());
        assert!(seen.iter().all(|&q| q), "{seen:?}");
        assert!(!quiet());
    }
}
