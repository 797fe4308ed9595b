//! Every figure of `demo`, `identify`, `attitude`, `allan` and `bench`, rendered on the shared data (the
//! ADIS16405 record, BROAD trial 02) and the embedded demo scenario: each planned .png exists, decodes as a
//! whole PNG (the png crate checks every chunk's CRC and the zlib stream) and has the pixel size its figure
//! kind states (mmae::plot::*_PX). docs/reference.md's "Figures" section describes what each one shows.
mod support;
use mmae::plot::{ALLAN_PX, HEATMAP_PX, LINES_PX, LOGLOG_PX, REST_PX};
use std::path::Path;
use std::process::Command;

fn stated_size(name: &str) -> (u32, u32) {
    match name {
        "allan.png" => ALLAN_PX,
        "rest_phases.png" => REST_PX,
        n if n.starts_with("bench_") => LOGLOG_PX,
        n if n.starts_with("posterior_heatmap") => HEATMAP_PX,
        "attitude_bank_posterior.png" | "rms_over_grid.png" => HEATMAP_PX,
        _ => LINES_PX,
    }
}

fn check_pngs(dir: &Path, expected: &[&str]) {
    let mut found: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png"))
        .collect();
    found.sort();
    let mut want: Vec<String> = expected.iter().filter(|n| n.ends_with(".png")).map(|s| s.to_string()).collect();
    want.sort();
    assert_eq!(found, want, "{}: the figures written vs those planned", dir.display());
    for n in &found {
        let f = std::fs::File::open(dir.join(n)).unwrap();
        let mut r = png::Decoder::new(f).read_info().unwrap_or_else(|e| panic!("{n}: {e}"));
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).unwrap_or_else(|e| panic!("{n}: not a whole PNG: {e}"));
        assert_eq!((info.width, info.height), stated_size(n), "{n}: pixel size");
        // not blank: a figure has ink (more than one distinct colour)
        let first = &buf[..3];
        assert!(buf.chunks(3).any(|px| px != first), "{n}: blank image");
        println!("{}: {n} {}x{} ok", dir.display(), info.width, info.height);
    }
}

fn run(args: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_mmae")).args(args).args(["--quiet"]).output().unwrap();
    assert!(o.status.success(), "mmae {args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn every_figure_is_a_valid_png_of_its_size() {
    let d = support::tmpdir("figures");
    let p = |n: &str| d.join(n).to_str().unwrap().to_string();
    run(&["demo", "--out", &p("demo"), "--backend", "cpu"]);
    check_pngs(&d.join("demo"), mmae::pipeline::demo::run::DEMO_FILES);
    run(&["bench", "--n", "49,1024", "--backends", "cpu", "--budget", "0.05", "--block", "200", "--out", &p("bench")]);
    check_pngs(&d.join("bench"), mmae::pipeline::bench::run::BENCH_FILES);
    let mut ident = mmae::pipeline::report::IDENTIFICATION_FILES.to_vec();
    ident.extend_from_slice(mmae::pipeline::input::NOISE_REPORT_FILES);
    ident.extend_from_slice(mmae::pipeline::report::PER_AXIS_HEATMAPS);
    if let Some(adis) = support::shared_data("adis16405/adis16405_imu1_static_100Hz.csv.gz") {
        let f = adis.to_str().unwrap();
        run(&["identify", f, "--backend", "cpu", "--out", &p("identify")]);
        check_pngs(&d.join("identify"), &ident);
        run(&["allan", f, "--backend", "cpu", "--out", &p("allan")]);
        check_pngs(&d.join("allan"), mmae::pipeline::input::NOISE_REPORT_FILES);
    }
    // a flight log that moves, then rests: its rest phases found and drawn
    if let Some(ulg) = support::shared_data("px4/px4_sample_flight.ulg") {
        run(&["identify", ulg.to_str().unwrap(), "--max-gap", "100", "--backend", "cpu", "--out", &p("rest")]);
        let mut with_rest = ident.clone();
        with_rest.push(mmae::pipeline::input::REST_FIGURE);
        check_pngs(&d.join("rest"), &with_rest);
    }
    if let Some(broad) = support::shared_data("broad/broad_02_slow_rotation_B.csv") {
        run(&[
            "attitude",
            broad.to_str().unwrap(),
            "--backend",
            "cpu",
            "--att-grid",
            "7x9",
            "--grid",
            "16x16",
            "--best-fixed",
            "--out",
            &p("attitude"),
        ]);
        let mut att = mmae::pipeline::report::IDENTIFICATION_FILES.to_vec();
        att.extend_from_slice(mmae::pipeline::attitude::ATTITUDE_FILES);
        check_pngs(&d.join("attitude"), &att);
    }
    let _ = std::fs::remove_dir_all(&d);
}
