//! `mmae demo`: the paper's simulation on the embedded scenario (`run` does the work).
pub mod run;

use crate::io::out::OutDir;
use crate::options::DemoOptions;
use crate::pipeline::demo::run as run_demo;
use crate::pipeline::error::usage;
use crate::pipeline::input::progress;
use crate::Result;
use mmae_core::bank::memory;
use mmae_core::model::Scenario;
use std::time::Instant;

pub fn demo(a: DemoOptions) -> Result<()> {
    let t0 = Instant::now();
    if a.grid_n == 0 || a.grid_n.is_multiple_of(2) {
        return Err(usage("--grid-n", format!("{} must be odd (the truth is the centre point)", a.grid_n)).into());
    }
    let n = memory::grid_count(a.grid_n, a.grid_n)?;
    let s = Scenario::demo(a.seed);
    // the histories: E[Q], E[R] per sample and, for small grids, each hypothesis' bias and weight
    let extra = (s.n_samples() as u64).saturating_mul(16);
    memory::check_named(&format!("grid {0}x{0}", a.grid_n), n, a.common.backend, extra)?;
    let out = OutDir::plan(&a.out, a.common.force, run_demo::DEMO_FILES)?;
    let opt = run_demo::Settings {
        backend: a.common.backend,
        grid_n: a.grid_n,
        progress: progress(&a.common),
        record_hypotheses: a.grid_n <= 15,
    };
    let d = run_demo::run(&s, &opt)?;
    run_demo::write_outputs(&d, &out, t0.elapsed().as_secs_f64())
}
