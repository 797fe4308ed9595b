//! The bias bank on the GPU (WGSL kernels through wgpu, f32) beside the f64 CPU engine on the same
//! samples, 16,384 hypotheses. Without an adapter it says so and exits 0. `WGPU_BACKEND`,
//! `WGPU_ADAPTER_NAME` and `WGPU_POWER_PREF` choose the adapter (a software one such as llvmpipe too).
//!
//! Run: `cargo run --release -p mmae-core --features gpu --example gpu_bank`
use mmae_core::bank::bias::simulated;
use mmae_core::bank::{Backend, Bank, BankConfig, BankError, Grid};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (q, r) = (1e-9, 1e-4);
    let samples = simulated(11, 10_000, q, r, 0);
    let grid = Grid::log_spaced(128, 128, (q * 1e-3, q * 1e3), (r * 1e-2, r * 1e2))?;
    let cfg = BankConfig { block_len: 500, ..Default::default() };
    let mut gpu = match Bank::new(grid.clone(), cfg, Backend::Gpu) {
        Ok(b) => b,
        Err(BankError::Gpu(e)) => {
            println!("no GPU engine here ({e}); nothing to run");
            return Ok(());
        }
        Err(e) => return Err(e.into()),
    };
    let mut cpu = Bank::new(grid, cfg, Backend::Cpu)?;
    let t0 = std::time::Instant::now();
    let g = gpu.process(&samples, |_, _| {})?;
    let gpu_s = t0.elapsed().as_secs_f64();
    let c = cpu.process(&samples, |_, _| {})?;
    println!("{}: E[Q] {:.4e}, E[R] {:.5e} in {gpu_s:.2} s", gpu.engine_name(), g.q_mean, g.r_mean);
    println!("{}: E[Q] {:.4e}, E[R] {:.5e}", cpu.engine_name(), c.q_mean, c.r_mean);
    // f32 against f64: E[Q] and E[R] within 1e-3 relative, the tolerance docs/backends.md derives for
    // 1e5 samples (f32 rounding adds ~1e-2 nats per hypothesis there, moving a mean by ~1e-2 of its
    // spread); over these 1e4 samples it holds with room
    let (dq, dr) = ((g.q_mean / c.q_mean - 1.0).abs(), (g.r_mean / c.r_mean - 1.0).abs());
    println!("relative differences: E[Q] {dq:.1e}, E[R] {dr:.1e}");
    if dq > 1e-3 || dr > 1e-3 {
        return Err("the GPU and CPU banks differ by more than 1e-3 relative".into());
    }
    Ok(())
}
