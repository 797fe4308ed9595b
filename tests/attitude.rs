//! `mmae attitude` end to end on simulated records: the gyro offset is estimated from the star readings,
//! a file's measured attitude (a real star tracker or motion-capture log) replaces the simulated star
//! camera, and the truth only scores.
mod support;
use support::mmae_env;

fn json(args: &[&str]) -> serde_json::Value {
    let (code, err, out) = mmae_env(args, &[]);
    assert_eq!(code, 0, "{args:?}: {err}");
    serde_json::from_str(&out).unwrap()
}

/// The gyro offset comes from the star readings (simulated here from the truth at its own sample times, so
/// the gyro lags them as it lags the truth), within 0.5 ms.
#[test]
fn gyro_offset_is_estimated_from_the_star_readings() {
    let d = support::tmpdir("att_offset");
    for lag in ["0", "0.0035", "0.012"] {
        let f = d.join(format!("lag{lag}.csv"));
        let fs = f.to_str().unwrap();
        let (code, err, _) =
            mmae_env(&["simulate", "--out", fs, "--duration", "60", "--profile", "hand-held", "--gyro-offset", lag, "--q", "1e-12"], &[]);
        assert_eq!(code, 0, "{err}");
        let v = json(&["attitude", fs, "--json", "--quiet", "--grid", "8x8", "--att-grid", "3x7"]);
        let est = v["data"]["gyro_offset_s"].as_f64().unwrap();
        let want: f64 = lag.parse().unwrap();
        let post = &v["attitude_bank"]["posterior"]["gyro_offset_s"];
        let (lo, hi) = (post["lo95"].as_f64().unwrap(), post["hi95"].as_f64().unwrap());
        println!("lag {lag}: bank {est} [{lo}, {hi}], stars {}", v["data"]["gyro_offset_from_stars"]);
        assert!((est - want).abs() < 5e-4 && lo < hi, "lag {lag}: estimated {est} [{lo}, {hi}]");
        assert_eq!(v["data"]["gyro_offset_how"], "estimated from the star readings");
        assert!(v["data"]["gyro_offset_from_stars"]["resolved"].as_bool().unwrap());
    }
}

/// A file with measured attitude (`mq_*`, the truth at 5 Hz with 1 mrad of noise, at the truth's own times)
/// and the same file with its truth columns moved by 6 rows give the same estimates, to the last bit: the
/// offset, the star sigma, Q and R, their posteriors and every round's grid. Only the scores differ.
#[test]
fn moving_the_truth_changes_no_estimate() {
    use mmae::io::{read_recording, ReadOptions};
    use mmae_core::model::{simulate::star_readings, StarTracker};
    let d = support::tmpdir("att_truth_moved");
    let sim = d.join("sim.csv");
    let (code, err, _) = mmae_env(
        &["simulate", "--out", sim.to_str().unwrap(), "--duration", "60", "--profile", "hand-held", "--gyro-offset", "0.005"],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    let rec = read_recording(sim.to_str().unwrap(), &ReadOptions::default()).unwrap();
    let stars = star_readings(&rec, &StarTracker { rate_hz: 5.0, sigma_rad: 1e-3 }, 7);
    let text = std::fs::read_to_string(&sim).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let head: Vec<&str> = lines[0].split(',').collect();
    let tcols: Vec<usize> = ["qw", "qx", "qy", "qz", "truth_ok"].iter().map(|n| head.iter().position(|c| c == n).unwrap()).collect();
    let write = |name: &str, shift: usize| {
        let rows: Vec<Vec<&str>> = lines[1..].iter().map(|l| l.split(',').collect()).collect();
        let mut moved = format!("{}\n", lines[0]);
        for k in 0..rows.len() {
            // the truth `shift` rows later (wrapped round at the end)
            let mut f = rows[k].clone();
            for &c in &tcols {
                f[c] = rows[(k + shift) % rows.len()][c];
            }
            moved += &format!("{}\n", f.join(","));
        }
        let p = d.join(name);
        std::fs::write(&p, support::with_measured_attitude(&moved, &stars)).unwrap();
        p
    };
    let (a, b) = (write("a.csv", 0), write("b.csv", 6));
    let run = |p: &std::path::Path| json(&["attitude", p.to_str().unwrap(), "--json", "--quiet", "--att-grid", "5x9", "--grid", "8x8"]);
    let (va, vb) = (run(&a), run(&b));
    for key in ["map_offset_s", "star_sigma_rad", "map_q", "map_r", "posterior"] {
        assert_eq!(va["attitude_bank"][key], vb["attitude_bank"][key], "{key}");
    }
    let grids = |v: &serde_json::Value| -> Vec<serde_json::Value> {
        v["attitude_bank"]["rounds"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| serde_json::json!([r["offset_s"], r["star_sigma_rad"], r["q"], r["r"]]))
            .collect()
    };
    assert_eq!(grids(&va), grids(&vb), "the rounds' grids");
    assert_eq!(va["data"]["gyro_offset_from_stars"], vb["data"]["gyro_offset_from_stars"]);
    let off = va["data"]["gyro_offset_s"].as_f64().unwrap();
    assert!((off - 0.005).abs() < 5e-4, "offset {off}");
    // the scores read the truth, so they move
    assert_ne!(va["attitude"]["rms_error_rad"]["mmae"], vb["attitude"]["rms_error_rad"]["mmae"]);
}

#[test]
fn measured_attitude_columns_replace_the_simulated_star_camera() {
    let d = support::tmpdir("att_meas");
    let sim = d.join("sim.csv");
    let (code, err, _) = mmae_env(&["simulate", "--out", sim.to_str().unwrap(), "--duration", "120", "--profile", "slew"], &[]);
    assert_eq!(code, 0, "{err}");
    // the truth every 100th sample (1 Hz), as measured columns, and no truth columns
    let text = std::fs::read_to_string(&sim).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|c| *c == n).unwrap();
    let mut out = String::from("# measured attitude at 1 Hz\nt_s,gx_rad_s,gy_rad_s,gz_rad_s,mq_w,mq_x,mq_y,mq_z,mq_ok\n");
    for (k, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        let g = [f[col("t_s")], f[col("gx_rad_s")], f[col("gy_rad_s")], f[col("gz_rad_s")]].join(",");
        if k % 100 == 0 {
            out += &format!("{g},{},{},{},{},1\n", f[col("qw")], f[col("qx")], f[col("qy")], f[col("qz")]);
        } else {
            out += &format!("{g},0,0,0,0,0\n");
        }
    }
    let m = d.join("measured.csv");
    std::fs::write(&m, out).unwrap();
    let v = json(&["attitude", m.to_str().unwrap(), "--json", "--quiet", "--att-grid", "5x9", "--att-likelihood", "gaussian"]);
    assert!(v["star_tracker"]["source"].as_str().unwrap().starts_with("measured"), "{}", v["star_tracker"]);
    assert_eq!(v["star_tracker"]["readings"], 120);
    // no truth: no RMS error, no bias channel, the bank's EKF still reports its NIS
    assert!(v["attitude"]["rms_error_rad"]["mmae"].is_null(), "{}", v["attitude"]);
    assert!(v["identification"].is_null());
    // a consistent filter's NIS averages its 3 degrees of freedom; the bank's chosen EKF within a factor of 2
    let nis = v["attitude"]["mean_nis"]["mmae"].as_f64().unwrap();
    println!("measured attitude without truth: mean NIS {nis}");
    assert!((1.5..6.0).contains(&nis), "mean NIS {nis}");
    // the deployment path: the whole output without a truth, the exports from the attitude bank's tuning,
    // and no error figure (nothing scores it)
    let out = d.join("out");
    let args =
        ["attitude", m.to_str().unwrap(), "--quiet", "--att-grid", "5x9", "--att-likelihood", "gaussian", "--out", out.to_str().unwrap()];
    let (code, err, table) = mmae_env(&[&args[..], &["--export", "kalibr,px4"]].concat(), &[]);
    assert_eq!(code, 0, "{err}");
    for f in ["summary.json", "report.html", "kalibr.yaml", "px4.params", "attitude_bank_posterior.png"] {
        assert!(out.join(f).is_file(), "{f} not written: {err}");
    }
    assert!(!out.join("attitude_error.png").exists() && !out.join("attitude.csv").exists());
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["export"]["effective"], true, "{}", s["export"]);
    // the table carries the numbers the files do
    let n = s["export"]["n_rad_sqrt_s"].as_f64().unwrap();
    let kalibr = std::fs::read_to_string(out.join("kalibr.yaml")).unwrap();
    assert!(kalibr.contains(&format!("gyroscope_noise_density: {n:.6e}")), "{kalibr}");
    assert!(table.contains(&format!("{n:.4e} rad/s/sqrt(Hz)")), "{table}");
    assert!(kalibr.contains("rostopic: /imu0   # the input was no ROS bag"), "{kalibr}");
    // best-fixed needs a truth
    let (code, err, _) = mmae_env(&["attitude", m.to_str().unwrap(), "--best-fixed"], &[]);
    assert_eq!(code, 2);
    assert!(err.contains("--best-fixed: needs a truth attitude"), "{err}");
}

/// The attitude bank's simulation target: errors the two-stage scheme cannot see (scale factor 0.1-0.3 %,
/// misalignment 0.5-1 mrad, a star tracker noisier than the filter assumes), 50 seeds (printed): the
/// attitude bank's EKF (default options: Student-t, MAP, the filters' star sigma chosen by evidence from
/// the given 1 mrad x 2^(k/2)) within 2 % of the oracle EKF, which knows the true star sigma and takes the
/// best fixed (Q, R) on the bank's grid against the simulator's truth, on average over the seeds.
#[test]
fn attitude_bank_near_the_oracle_with_unmodelled_errors() {
    use mmae::pipeline::attitude::bank as ab;
    use mmae_core::attitude::GyroNoise;
    use mmae_core::bank::attitude::InnovationLikelihood;
    use mmae_core::bank::{Backend, Grid};
    use mmae_core::model::{simulate::star_readings, RateProfile, Scenario, StarTracker};
    let seeds: Vec<u64> = (1000..1050).collect();
    let lik: InnovationLikelihood = match std::env::var("MMAE_TEST_LIK").as_deref() {
        Ok("gaussian") => InnovationLikelihood::Gaussian,
        _ => InnovationLikelihood::DEFAULT,
    };
    let mut ratios = Vec::new();
    let mut chosen = Vec::new();
    for &seed in &seeds {
        let s = Scenario {
            duration_s: 120.0,
            q: [1e-12; 3],
            r: [1e-5; 3],
            profile: RateProfile::hand_held(),
            scale_factor: [3e-3, -2e-3, 1e-3],
            misalignment: [1e-3, -1e-3, 5e-4],
            ..Scenario::demo(seed)
        };
        let rec = mmae_core::model::simulate(&s);
        // the star tracker's noise is 1.5 mrad; the filters assume 1 mrad
        let stars = star_readings(&rec, &StarTracker { rate_hz: 5.0, sigma_rad: 1.5e-3 }, seed);
        let (sig, sb0) = (1e-3, 0.01);
        let grid = Grid::log_spaced(ab::DEFAULT_SHAPE.0, ab::DEFAULT_SHAPE.1, ab::DEFAULT_Q_RANGE, ab::DEFAULT_R_RANGE).unwrap();
        let sigmas = match std::env::var("MMAE_TEST_SIGMA").as_deref() {
            Ok("off") => vec![sig],
            _ => ab::star_sigma_candidates(sig),
        };
        let start = mmae::pipeline::attitude::search::Start {
            offset: mmae::pipeline::attitude::search::OffsetStart::Fixed(0.0),
            sigma_searched: sigmas.len() > 1,
            sigmas,
            grid_q: grid.q_axis.clone(),
            grid_r: grid.r_axis.clone(),
            limits: mmae::pipeline::attitude::search::Limits::DEFAULT,
            max_rounds: 0,
            refine: None,
        };
        let search =
            mmae::pipeline::attitude::search::search(&rec, &stars, start, &ab::BankRun::new(sb0, lik, Backend::Cpu), false).unwrap();
        let all = |_k: usize| true;
        let bank = ab::ekf_with(&rec, &stars, GyroNoise { q: search.map[2], r: search.map[3] }, search.map[1], sb0, &all).rms;
        let (rms, best) = ab::best_fixed(&rec, &stars, &grid, 0.0, 1.5e-3, sb0, &all, 0).coarse;
        ratios.push(bank / rms[best]);
        chosen.push(search.map[1]);
    }
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    let worst = ratios.iter().copied().fold(0.0, f64::max);
    let ms = chosen.iter().sum::<f64>() / chosen.len() as f64;
    println!(
        "seeds {}..{}: attitude bank / oracle RMS mean {mean:.4}, worst {worst:.4} ({lik:?}); star sigma chosen, mean {ms:.3e} rad (true 1.5e-3)",
        seeds[0],
        seeds[seeds.len() - 1]
    );
    assert!(mean <= 1.02, "mean ratio {mean}");
}

/// A simulated star tracker faster than the gyro is refused, naming both rates (it used to be capped at
/// the gyro's rate without a word).
#[test]
fn star_rate_above_the_gyro_rate_is_refused() {
    let d = support::tmpdir("att_star_rate");
    let f = d.join("s.csv");
    let (code, err, _) = mmae_env(&["simulate", "--out", f.to_str().unwrap(), "--duration", "20", "--profile", "hand-held"], &[]);
    assert_eq!(code, 0, "{err}");
    let (code, err, _) = mmae_env(&["attitude", f.to_str().unwrap(), "--star-rate", "1000"], &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--star-rate: 1000 Hz is above the gyro's 100.0000 Hz"), "{err}");
}

/// The attitude bank's own options fail before the file is read (the file here does not exist).
#[test]
fn attitude_options_fail_before_any_work() {
    for (args, needle) in [
        (vec!["attitude", "/nonexistent/x.csv", "--att-block", "0"], "--att-block: must be at least 1"),
        (vec!["attitude", "/nonexistent/x.csv", "--att-star-sigmas", "1e-3,abc"], "--att-star-sigmas: '1e-3,abc'"),
        (vec!["attitude", "/nonexistent/x.csv", "--att-grid", "0x3"], "--att-grid"),
        (vec!["attitude", "/nonexistent/x.csv", "--att-star-sigmas", "0"], "--att-star-sigmas"),
        (vec!["attitude", "/nonexistent/x.csv", "--att-cal-sigma", "0.01,0"], "--att-cal-sigma"),
        (vec!["attitude", "/nonexistent/x.csv", "--att-cal-walk=0,-1e-4"], "--att-cal-walk: -0.0001 is not a finite number >= 0"),
    ] {
        let (code, err, _) = mmae_env(&args, &[]);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(needle) && !err.contains("cannot open"), "{args:?}: {err}");
    }
}

/// The filter's gyro model by evidence. A hand-held record whose gyro has a known M (scale factors
/// 0.5 %, misalignments 0.3 %): the full model is chosen with a prior sd of their size and no walk to
/// speak of (M is constant), M's entries lie within 4 sds of the truth and
/// its attitude error is below the 6-state filter's (`--att-model paper`, same record). A record without
/// rotation (the same scale factors, which then change no reading) keeps the 6-state model: the
/// calibration's states explain nothing and pay their prior's Occam factor.
#[test]
fn the_gyro_model_is_chosen_by_evidence() {
    let d = support::tmpdir("att_model");
    let moving = d.join("moving.csv");
    let ms = moving.to_str().unwrap();
    let (code, err, _) = mmae_env(
        &[
            "simulate",
            "--out",
            ms,
            "--duration",
            "60",
            "--profile",
            "hand-held",
            "--q",
            "1e-12",
            "--r",
            "1e-6",
            "--scale-factor=5e-3,-4e-3,6e-3",
            "--misalignment=3e-3,-2e-3,2.5e-3",
            "--nonorthogonality=-3e-3,2e-3,3e-3",
        ],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    let s = mmae_core::model::Scenario {
        scale_factor: [5e-3, -4e-3, 6e-3],
        misalignment: [3e-3, -2e-3, 2.5e-3],
        nonorthogonality: [-3e-3, 2e-3, 3e-3],
        ..mmae_core::model::Scenario::demo(0)
    };
    let truth = s.gyro_matrix();
    let fast = ["--json", "--quiet", "--star-rate", "5", "--grid", "8x8", "--att-grid", "5x9", "--att-refine", "3"];
    let v = json(&[&["attitude", ms][..], &fast[..]].concat());
    let ab = &v["attitude_bank"];
    println!("moving: {}", ab["model"]["words"]);
    assert_eq!(ab["model"]["chosen"], "full", "{}", ab["model"]);
    // the entries' size (0.2-0.6 %) is what the prior kept says, and a constant M keeps no walk to speak of
    let full = &ab["model"]["map"]["full"];
    let (prior, walk) = (full["prior_sigma"].as_f64().unwrap(), full["walk"].as_f64().unwrap());
    assert!((1e-3..=1e-2).contains(&prior), "prior sd {prior}: {full}");
    assert!(walk <= 1e-5, "walk {walk}: {full}");
    for e in ab["calibration"]["entries"].as_array().unwrap() {
        let (i, j) = (e["row"].as_u64().unwrap() as usize, e["col"].as_u64().unwrap() as usize);
        let (est, sd) = (e["value"].as_f64().unwrap(), e["sd"].as_f64().unwrap());
        assert!((est - truth[i][j]).abs() < 4.0 * sd, "M{i}{j}: {est} +- {sd} vs {}", truth[i][j]);
        assert!(e["resolved"].as_bool().unwrap());
    }
    let paper = json(&[&["attitude", ms][..], &fast[..], &["--att-model", "paper"][..]].concat());
    assert_eq!(paper["attitude_bank"]["model"]["chosen"], "paper");
    assert!(paper["attitude_bank"]["calibration"].is_null());
    // the faster half's excess innovation variance along and across the rotation axis, and its share
    // along it (the split is tested in pipeline/attitude/nis.rs), in both filters' summaries
    for w in [&v, &paper] {
        let n = &w["attitude_bank"]["nis_by_rate"];
        let (along, across) = (n["fast_half_excess_along_rate_rad2"].as_f64(), n["fast_half_excess_across_rate_rad2"].as_f64());
        assert!(along.is_some_and(f64::is_finite) && across.is_some_and(f64::is_finite), "{n}");
        let share = n["fast_half_excess_share_along_rate"].as_f64();
        assert!(share.is_none_or(|a| (0.0..=1.0).contains(&a)), "{n}");
    }
    let (cal_rms, paper_rms) =
        (v["attitude"]["rms_error_rad"]["mmae"].as_f64().unwrap(), paper["attitude"]["rms_error_rad"]["mmae"].as_f64().unwrap());
    println!("RMS: calibrated {cal_rms:.4e}, 6-state {paper_rms:.4e}");
    assert!(cal_rms < 0.8 * paper_rms, "calibrated {cal_rms} vs 6-state {paper_rms}");

    let slow = d.join("slow.csv");
    let ss = slow.to_str().unwrap();
    let (code, err, _) = mmae_env(
        &[
            "simulate",
            "--out",
            ss,
            "--duration",
            "60",
            "--profile",
            "static",
            "--q",
            "1e-12",
            "--r",
            "1e-6",
            "--scale-factor=5e-3,-4e-3,6e-3",
        ],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    let v = json(&[&["attitude", ss][..], &fast[..]].concat());
    println!("slow: {}", v["attitude_bank"]["model"]["words"]);
    assert_eq!(v["attitude_bank"]["model"]["chosen"], "paper", "{}", v["attitude_bank"]["model"]);
    assert!(v["attitude_bank"]["model"]["words"].as_str().unwrap().contains("does not resolve"));
}
