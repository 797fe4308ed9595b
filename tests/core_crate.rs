//! The engine is a library others embed: `mmae-core`'s dependency tree (normal edges, default features)
//! holds none of the application's dependencies (the command line, file formats, plotting, progress bars,
//! the Python binding), and wgpu comes only with its `gpu` feature; `mmae-io`'s (the readers and exports)
//! holds the formats' crates but not the command line, the GPU, plotting or Python. Skipped, with a printed
//! reason, where cargo cannot be run.
mod support;
use std::process::Command;

/// The crates of `cargo tree -p PACKAGE -e normal` with `features`, or None where cargo fails.
fn tree_of(package: &str, features: &[&str]) -> Option<Vec<String>> {
    let mut c = Command::new(env!("CARGO"));
    c.args(["tree", "-p", package, "-e", "normal", "--prefix", "none", "--offline"]).current_dir(env!("CARGO_MANIFEST_DIR"));
    if !features.is_empty() {
        c.args(["--features", &features.join(",")]);
    }
    let o = c.output().ok()?;
    if !o.status.success() {
        eprintln!("cargo tree: {}", String::from_utf8_lossy(&o.stderr));
        return None;
    }
    Some(String::from_utf8_lossy(&o.stdout).lines().filter_map(|l| l.split_whitespace().next()).map(str::to_string).collect())
}

fn tree(features: &[&str]) -> Option<Vec<String>> {
    tree_of("mmae-core", features)
}

/// The application's dependencies, none of which the engine may pull in.
const APPLICATION: &[&str] = &["clap", "plotters", "rusqlite", "indicatif", "pyo3", "mcap", "flate2", "serde_json", "ctrlc"];

#[test]
fn the_core_has_none_of_the_applications_dependencies() {
    let Some(core) = tree(&[]) else {
        support::skipped("the_core_has_none_of_the_applications_dependencies", "cargo tree failed");
        return;
    };
    assert!(core.iter().any(|c| c == "nalgebra"), "the tree was not read: {core:?}");
    let found: Vec<&String> = core.iter().filter(|c| APPLICATION.contains(&c.as_str()) || c.starts_with("wgpu")).collect();
    assert!(found.is_empty(), "mmae-core depends on {found:?}");
    let gpu = tree(&["gpu"]).expect("cargo tree with the gpu feature");
    assert!(gpu.iter().any(|c| c == "wgpu"), "the gpu feature brings no wgpu");
    let found: Vec<&String> = gpu.iter().filter(|c| APPLICATION.contains(&c.as_str())).collect();
    assert!(found.is_empty(), "mmae-core with gpu depends on {found:?}");
}

#[test]
fn the_readers_have_no_command_line_gpu_plotting_or_python() {
    let Some(io) = tree_of("mmae-io", &[]) else {
        support::skipped("the_readers_have_no_command_line_gpu_plotting_or_python", "cargo tree failed");
        return;
    };
    assert!(io.iter().any(|c| c == "mmae-core") && io.iter().any(|c| c == "rusqlite"), "the tree was not read: {io:?}");
    let found: Vec<&String> =
        io.iter().filter(|c| ["clap", "plotters", "pyo3", "numpy"].contains(&c.as_str()) || c.starts_with("wgpu")).collect();
    assert!(found.is_empty(), "mmae-io depends on {found:?}");
}
