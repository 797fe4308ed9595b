//! Composite noise models: the GPU engine against the f64 engines, the identification's
//! posterior against the truth, and model selection by evidence on simulated records.
//!
//! GPU tolerance, and why it holds: the kernel runs the filter in f32 (relative rounding 6e-8 per
//! operation) with the readings centred and the sums centred (ln(S/rm), e^2/S - 1) and summed in two
//! levels (per block in registers, then into the column), then the host combines in f64. After n
//! readings a hypothesis' ln L is off by about sqrt(n) x 6e-8 x (the size of one centred term, ~1)
//! from the sums plus the f32 filter's suboptimal gain (second order, negligible): about 1e-5 nats at
//! n = 3e4 from the sums, but the covariance recursion's rounding is systematic per hypothesis (its
//! sequence repeats) and moves ln S by ~6e-8 relative every reading: n x 6e-8 ~ 2e-3 nats at 3e4.
//! Bound used: 0.02 nats per hypothesis, and the posterior means of every parameter within 1 % of
//! their posterior spread (what a user reads). Measured values are printed.
mod support;
use mmae_core::bank::composite::{run, NdGrid};
use mmae_core::bank::Backend;
use mmae_core::model::composite::{simulate_axis, Model};

#[test]
fn gpu_engine_matches_the_f64_engines() {
    let Some(ctx) = support::gpu_or_skip("composite gpu engine") else { return };
    // three states; four with an oscillation's rotation block; five
    for (name, theta, ranges, pts) in [
        (
            "wn+rw+gm+gm",
            vec![4e-5, 1e-12, 2e-8, 100.0, 1e-5, 0.05],
            vec![(3.8e-5, 4.2e-5), (1e-13, 1e-11), (1e-8, 4e-8), (30.0, 300.0), (5e-6, 2e-5), (0.02, 0.1)],
            vec![3; 6],
        ),
        (
            "wn+gm+osc+ma",
            vec![4e-5, 2e-8, 100.0, 1e-5, 20.0, 0.5, 5e-6],
            vec![(3.8e-5, 4.2e-5), (1e-8, 4e-8), (30.0, 300.0), (5e-6, 2e-5), (19.0, 21.0), (0.3, 0.8), (3e-6, 8e-6)],
            vec![3, 2, 2, 3, 3, 2, 2],
        ),
        // five states (the kernel's FIVE branch), with the rotation block
        (
            "wn+rw+gm+osc+ma",
            vec![4e-5, 1e-12, 2e-8, 100.0, 1e-5, 20.0, 0.5, 5e-6],
            vec![(3.8e-5, 4.2e-5), (1e-13, 1e-11), (1e-8, 4e-8), (30.0, 300.0), (5e-6, 2e-5), (19.0, 21.0), (0.3, 0.8), (3e-6, 8e-6)],
            vec![3, 2, 2, 2, 3, 3, 2, 2],
        ),
    ] {
        let m = Model::parse(name).unwrap();
        let mut z = simulate_axis(&m, &theta, 0.01, 30_000, 3, 0);
        for k in (0..z.len()).filter(|k| k % 7919 == 11) {
            z[k] = f64::NAN;
        }
        // the readings with a turn-on bias, as a gyro gives them
        let z: Vec<f64> = z.iter().map(|v| v + 0.004).collect();
        let g = NdGrid::log_spaced(&ranges, &pts).unwrap();
        let hyps = g.state_spaces(&m, 0.01);
        let cpu = run(Backend::Cpu, &m, &g, &z, 0.01, 1e-2, &|_| {}).unwrap().log_likelihood;
        // 729, 432 and 864 hypotheses in chunks of 256: the split path
        let gpu = mmae_core::bank::gpu::composite::run(&ctx, &hyps, &z, 1e-2, Some(256), &|_| {}).unwrap();
        let worst = cpu.iter().zip(&gpu).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        eprintln!("{name}: composite gpu vs cpu: max |d ln L| = {worst:.3e} nats over {} hypotheses", g.len());
        assert!(worst < 0.02, "{name}: max |d ln L| {worst}");
        // the posterior means per parameter
        let dim = theta.len();
        let post = |ll: &[f64]| {
            let mx = ll.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let w: Vec<f64> = ll.iter().map(|v| (v - mx).exp()).collect();
            let t: f64 = w.iter().sum();
            (0..dim)
                .map(|d| {
                    let mean: f64 = (0..g.len()).map(|i| w[i] / t * g.point(i)[d]).sum();
                    let var: f64 = (0..g.len()).map(|i| w[i] / t * (g.point(i)[d] - mean).powi(2)).sum();
                    (mean, var.sqrt())
                })
                .collect::<Vec<_>>()
        };
        for (d, ((a, sa), (b, _))) in post(&cpu).into_iter().zip(post(&gpu)).enumerate() {
            eprintln!("  {name} parameter {d}: cpu {a:.6e} gpu {b:.6e} ({:.2e} spreads)", (a - b).abs() / (sa + 1e-12 * a.abs()));
            assert!((a - b).abs() <= 0.01 * sa + 1e-12 * a.abs(), "{name} parameter {d}: {a} vs {b} (spread {sa})");
        }
    }
}

/// `auto` on a simulated wn+rw+gm record whose components the record identifies: the true model is
/// chosen and every parameter's posterior mean lies within 4 posterior sigmas of the truth.
#[test]
fn auto_chooses_the_true_model_and_covers_the_truth() {
    use mmae::pipeline::composite::{nested_start, select, Options};
    let truth = Model::parse("wn+rw+gm").unwrap();
    // 2000 s at 100 Hz: a random walk of K 2.1e3 deg/h/sqrt(h) and a 1 mrad/s Gauss-Markov term of 2 s,
    // each identified in this record (the Monte Carlo's values, Q 1e-11 and 316 urad/s at 20 s, are not
    // in 2e5 readings: there the random walk's posterior reaches the prior's floor and wn+rw+gm,
    // wn+gm+gm and wn+rw+gm+gm lie within 1 nat of evidence; an earlier version of this test passed on
    // them only because the ranking grid cut that posterior and called it identified)
    let theta = [4e-5, 1e-10, 1e-6, 2.0];
    let z = simulate_axis(&truth, &theta, 0.01, 200_000, 21, 0);
    let models: Vec<Model> = mmae_core::model::composite::catalogue();
    let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: Some(10), progress: false, screen: true, whittle: false };
    let sel = select(&models, None, &z, 0.01, &opt).unwrap();
    for c in &sel.candidates {
        eprintln!("  {}: ln L_ML {:.2}, ln Z {:?}, P {:.3e}", c.model, c.ml.ln_l, c.fit.as_ref().map(|f| f.ln_evidence), c.probability);
        if let Some(f) = &c.fit {
            eprintln!("    all identified {}; {}", f.all_identified(), f.how);
        }
    }
    let f = sel.chosen();
    assert_eq!(f.model, truth, "chose {}", f.model);
    for (p, t) in f.params.iter().zip(theta) {
        eprintln!("  {} {:.4e} +- {:.2e} (truth {t:e})", p.param.name, p.mean, p.std);
        assert!((p.mean - t).abs() < 4.0 * p.std, "{}: {} +- {} vs {t}", p.param.name, p.mean, p.std);
    }
    // a model's ML is not below that of a model it contains exactly (its components a subset, so the
    // nested start is that model's optimum with the extra components negligible)
    for a in &sel.candidates {
        for b in &sel.candidates {
            let exact = b.model.components.iter().all(|c| a.model.components.contains(c));
            if a.model.dim() > b.model.dim() && exact && nested_start(&a.model, &b.model, &b.ml.theta, 0.01).is_some() {
                assert!(a.ml.ln_l >= b.ml.ln_l - 0.05, "{} ML {} below nested {} ML {}", a.model, a.ml.ln_l, b.model, b.ml.ln_l);
            }
        }
    }
    let total: f64 = sel.candidates.iter().filter(|c| c.fit.is_some()).map(|c| c.probability).sum();
    assert!((total - 1.0).abs() < 1e-9, "probabilities of the run models sum to {total}");
    // the true model's Allan band meets the data's simultaneous intervals (a correct model fails that in
    // at most 5 % of records; stats::allan's Monte Carlo test), and fails both tests on readings 5 % larger
    use mmae_core::stats::allan::{allan_axis, averaging_factors};
    let ms = averaging_factors(z.len(), 5);
    let check = mmae::pipeline::composite::allan_check(f, &allan_axis(&z, 0.01, &ms, 0.95), 0.01);
    eprintln!("  Allan: {}", check.words());
    assert!(check.passes_simultaneous() && check.band.checked >= 20, "{}", check.words());
    let louder: Vec<f64> = z.iter().map(|v| 1.05 * v).collect();
    let wrong = mmae::pipeline::composite::allan_check(f, &allan_axis(&louder, 0.01, &ms, 0.95), 0.01);
    assert!(!wrong.passes() && !wrong.passes_simultaneous(), "{}", wrong.words());
}

/// Whittle's screen leaves the choice and the chosen posterior as the exact path on every model makes
/// them (a wn+gm+ma record of 6e4 readings, the ADIS16405 x axis' values, five members, two of which no
/// evidence could favour), screens out at least one member, and its likelihood differences between
/// models follow the exact ones' (within 6 nats plus 5 % of the difference).
#[test]
fn the_whittle_screen_keeps_the_exact_choice() {
    use mmae::pipeline::composite::{select, Options};
    let truth = Model::parse("wn+gm+ma").unwrap();
    let z = simulate_axis(&truth, &[2.2e-5, 1e-7, 30.0, 6e-6], 0.01, 60_000, 8, 0);
    let models: Vec<Model> = ["wn+rw", "wn+gm", "wn+rw+qn", "wn+gm+ma", "wn+gm+gm"].iter().map(|m| Model::parse(m).unwrap()).collect();
    let run = |screen, whittle| {
        select(&models, None, &z, 0.01, &Options { backend: Backend::Cpu, p0: 1e-2, points: None, progress: false, screen, whittle })
            .unwrap()
    };
    // `fast`: the screen with the exact path's banks; `exact`: every member fitted exactly; `lattices`: the
    // screen and the Whittle lattices (`--model-evidence whittle`), exact banks only where they can
    // change the choice
    let (fast, exact, lattices) = (run(true, false), run(false, false), run(true, true));
    let s = fast.screen.as_ref().expect("a record of 6e4 readings is screened");
    for w in &s.models {
        eprintln!("  {}: kept {}, Whittle ML {:.2} below the best ln Z_W", w.model, w.kept, s.gap(w).unwrap());
    }
    assert!(s.models.iter().any(|w| !w.kept), "the screen kept every member: it was not tested");
    assert_eq!(fast.chosen().model, exact.chosen().model);
    assert_eq!(fast.chosen().model, truth);
    for (a, b) in fast.chosen().params.iter().zip(&exact.chosen().params) {
        eprintln!("  {}: {:.5e} +- {:.2e} (screened) against {:.5e} +- {:.2e}", a.param.name, a.mean, a.std, b.mean, b.std);
        assert!((a.ln_mean - b.ln_mean).abs() < 0.2 * b.ln_std, "{}: posterior means apart", a.param.name);
        assert!((a.ln_std / b.ln_std - 1.0).abs() < 0.1, "{}: posterior spreads apart", a.param.name);
    }
    // Whittle's ML differences against the exact ones (every model the exact path fitted): a few nats
    // where models are close, where the screen decides, and a few per cent of a large gap (measured 4 %
    // on the paper's model against wn+gm here, whose gap is 940 nats)
    let exact_ml = |m: &Model| exact.candidates.iter().find(|c| &c.model == m).map(|c| c.ml.ln_l);
    let base = Model::paper();
    let (wb, eb) = (s.get(&base).unwrap().fit.ln_l, exact_ml(&base).unwrap());
    for w in &s.models {
        let (dw, de) = (w.fit.ln_l - wb, exact_ml(&w.model).unwrap() - eb);
        eprintln!("  {} - wn+rw: Whittle {dw:.2}, exact {de:.2}", w.model);
        assert!((dw - de).abs() < 6.0 + 0.05 * de.abs(), "{}: Whittle {dw} against exact {de}", w.model);
    }
    // the Whittle path: the same choice and posterior (within 2 % of a posterior sd), its Whittle
    // lattices' ln Z within their tolerance of the exact banks' wherever both ran, and at least one
    // exact ML fit saved
    assert!(lattices.fast);
    assert_eq!(lattices.chosen().model, exact.chosen().model);
    for (a, b) in lattices.chosen().params.iter().zip(&exact.chosen().params) {
        assert!((a.mean - b.mean).abs() <= 0.02 * b.std, "{}: {} against {} +- {}", a.param.name, a.mean, b.mean, b.std);
        assert!((a.std / b.std - 1.0).abs() <= 0.02, "{}: sd {} against {}", a.param.name, a.std, b.std);
    }
    let mut saved = 0;
    for c in &lattices.candidates {
        let w = c.whittle.as_ref().expect("every screened member has its lattice");
        let e = exact.candidates.iter().find(|e| e.model == c.model).and_then(|e| e.fit.as_ref());
        eprintln!(
            "  {}: Whittle lattice ln Z {:.2}, exact {:?}, its bank run on the Whittle path {}",
            c.model,
            w.ln_evidence,
            e.map(|f| f.ln_evidence),
            c.fit.is_some()
        );
        if let Some(e) = e.filter(|e| e.unresolved.is_empty()) {
            assert!((w.ln_evidence - e.ln_evidence).abs() < mmae::pipeline::composite::choice::WHITTLE_TOL, "{}", c.model);
        }
        saved += usize::from(!c.ml_exact);
    }
    assert!(saved > 0, "the Whittle path made every exact ML fit the screened exact path did");
}

/// `select` among `names` on 100 Hz readings `z`, with the CPU engine and `points` per parameter for the
/// chosen model, printing each candidate's ML and evidence.
/// Whittle's screen is off: these tests compare the exact maximum likelihood of every member, which the
/// screen would not compute for a member it leaves out (its own test: `the_whittle_screen_keeps_the_exact_choice`).
fn select_among(names: &[&str], z: &[f64], points: usize) -> mmae::pipeline::composite::Selection {
    use mmae::pipeline::composite::{select, Options};
    let models: Vec<Model> = names.iter().map(|m| Model::parse(m).unwrap()).collect();
    let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: Some(points), progress: false, screen: false, whittle: false };
    let sel = select(&models, None, z, 0.01, &opt).unwrap();
    for c in &sel.candidates {
        eprintln!("  {}: ln L_ML {:.2}, ln Z {:?}", c.model, c.ml.ln_l, c.fit.as_ref().map(|f| f.ln_evidence));
    }
    sel
}

/// A sensor whose output averages adjacent samples (wn+gm+ma, the reading noise an MA(1) with theta 0.17
/// as on the ADIS16405 record): the evidence prefers it to a fast Gauss-Markov term standing in for the
/// average (wn+gm+gm, which matches only the lag-1 correlation), and the posterior covers the truth.
#[test]
fn moving_average_noise_is_told_from_a_fast_gauss_markov_term() {
    let truth = Model::parse("wn+gm+ma").unwrap();
    let theta = [2.5e-5, 1e-6, 2.0, 6.3e-6];
    let z = simulate_axis(&truth, &theta, 0.01, 200_000, 5, 0);
    let sel = select_among(&["wn+gm", "wn+gm+gm", "wn+gm+ma"], &z, 10);
    let f = sel.chosen();
    assert_eq!(f.model, truth, "chose {}", f.model);
    // wn+gm+gm's best stand-in is far behind (on the ADIS record, 400 nats in 1e6 readings)
    let gg = sel.candidates.iter().find(|c| c.model.name() == "wn+gm+gm").unwrap();
    assert!(gg.ml.ln_l < f.ml.ln_l - 10.0, "wn+gm+gm ML {} vs wn+gm+ma {}", gg.ml.ln_l, f.ml.ln_l);
    for (p, t) in f.params.iter().zip(theta) {
        eprintln!("  {} {:.4e} +- {:.2e} (truth {t:e})", p.param.name, p.mean, p.std);
        assert!((p.mean - t).abs() < 4.0 * p.std, "{}: {} +- {} vs {t}", p.param.name, p.mean, p.std);
    }
}

/// A narrow-band line on top of averaged reading noise and a slow term (wn+gm+osc+ma, the shape of the
/// ADIS16405 z axis: a 20 Hz line of tau 0.25 s): the readings' spectral peak, the oscillation's ML
/// start, is at the line; the evidence prefers the model with the line to those that must spread its
/// power over first-order terms (wn+gm+gm+ma's ML is far behind), and the posterior covers the truth.
#[test]
fn an_oscillation_is_found_and_identified() {
    use mmae::pipeline::composite::spectral_peak;
    let truth = Model::parse("wn+gm+osc+ma").unwrap();
    let theta = [2.2e-5, 2e-7, 5.0, 2.5e-5, 20.0, 0.25, 5e-6];
    let z = simulate_axis(&truth, &theta, 0.01, 200_000, 8, 0);
    let peak = spectral_peak(&z, 0.01);
    assert!((peak - 20.0).abs() < 1.0, "spectral peak at {peak} Hz");
    let sel = select_among(&["wn+gm+ma", "wn+gm+gm+ma", "wn+gm+osc+ma"], &z, 5);
    let f = sel.chosen();
    eprintln!("  chosen {} on {}: {}", f.model, f.layout, f.how);
    assert_eq!(f.model, truth, "chose {}", f.model);
    // 4 points per parameter (the ranking pass's) and the 5 asked for give the same 5^7 principal-axes
    // lattice: the final pass keeps the ranking fit rather than running it again
    if f.grid.is_none() {
        assert!(f.earlier.is_empty(), "the same lattice was run again: {:?}", f.earlier);
    }
    let gg = sel.candidates.iter().find(|c| c.model.name() == "wn+gm+gm+ma").unwrap();
    assert!(gg.ml.ln_l < f.ml.ln_l - 100.0, "wn+gm+gm+ma ML {} vs the truth's {}", gg.ml.ln_l, f.ml.ln_l);
    for (p, t) in f.params.iter().zip(theta) {
        eprintln!("  {} {:.4e} +- {:.2e} {} (truth {t:e})", p.param.name, p.mean, p.std, p.param.unit);
        assert!((p.mean - t).abs() < 4.0 * p.std, "{}: {} +- {} vs {t}", p.param.name, p.mean, p.std);
    }
}

fn mmae(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_mmae")).args(args).output().unwrap()
}

/// The command line: simulate --noise-model, identify --model with every model file planned, written and
/// embedded, summary.json's models block; bad model names and parameter lists are refused (exit 2,
/// naming the option) before any work.
#[test]
fn identify_model_writes_its_outputs_and_refuses_bad_options() {
    let d = support::tmpdir("composite-cli");
    let f = d.join("gm.csv");
    let fs = f.to_str().unwrap();
    let o = mmae(&["simulate", "--noise-model", "wn+gm", "--theta", "4e-5,1e-7,5", "--duration", "300", "--out", fs]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = d.join("o");
    let o = mmae(&["identify", fs, "--model", "wn+gm", "--model-points", "12", "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let axes = s["models"]["axes"].as_array().unwrap();
    assert_eq!(axes.len(), 3);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    for a in axes {
        assert_eq!(a["chosen"], "wn+gm");
        let c = a["candidates"].as_array().unwrap().iter().find(|c| c["model"] == "wn+gm").unwrap();
        assert!(c["ln_evidence"].as_f64().unwrap().is_finite());
        // its ln Z checked by importance sampling: a three-parameter posterior on a fine grid, so they
        // agree (the sampler's accuracy against a brute-force integral: the composite module's tests)
        let e = &c["evidence_sampled"];
        let (sampled, se) = (e["ln_evidence"].as_f64().unwrap(), e["se"].as_f64().unwrap());
        assert_eq!(e["agrees_with_grid"].as_bool(), Some(true), "{e}");
        assert!((sampled - c["ln_evidence"].as_f64().unwrap()).abs() < 1.0 && se > 0.0 && se < 0.5, "{e}");
        assert!(e["draws"].as_u64().unwrap() >= 1000 && e["ess"].as_f64().unwrap() > 30.0, "{e}");
        assert_eq!(a["chosen_on_sampled_evidence"], "wn+gm");
        assert!(a["evidence_check"].as_str().unwrap().contains("agree with their grids"), "{}", a["evidence_check"]);
        let names: Vec<&str> = c["params"].as_array().unwrap().iter().map(|p| p["name"].as_str().unwrap()).collect();
        assert_eq!(names, ["R", "gm1_var", "gm1_tau"]);
        // the truth (R 4e-5, variance 1e-7, tau 5 s) inside 4 posterior sigmas
        for (p, t) in c["params"].as_array().unwrap().iter().zip([4e-5, 1e-7, 5.0]) {
            let (m, sd) = (p["mean"].as_f64().unwrap(), p["std"].as_f64().unwrap());
            assert!((m - t).abs() < 4.0 * sd, "{}: {m} +- {sd} vs {t}", p["name"]);
        }
        assert!(a["candidates"].as_array().unwrap().iter().any(|c| c["model"] == "wn+rw"), "the paper's model beside it");
        // the chosen model's segment test (its level and power: the stationarity module's Monte Carlo)
        let st = &a["stationarity"];
        assert_eq!((st["model"].as_str(), st["segments"].as_u64(), st["dof"].as_u64()), (Some("wn+gm"), Some(4), Some(9)), "{st}");
        let p = st["p_value"].as_f64().unwrap();
        // the ratio from the segments' and the pooled fit's own log-likelihoods, and its chi-square p on the
        // right side of 5 % (Wilson-Hilferty's quantiles, a margin either side for their approximation)
        let lr = st["likelihood_ratio"].as_f64().unwrap();
        let seg: f64 = st["segment_ln_l"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).sum();
        let want = (2.0 * (seg - st["pooled_ln_l"].as_f64().unwrap())).max(0.0);
        assert!((lr - want).abs() <= 1e-6 * want.max(1.0), "likelihood ratio {lr} against {want} from the fits");
        let (dof, p_chi2) = (st["dof"].as_f64().unwrap(), st["p_chi2"].as_f64().unwrap());
        if lr > support::chi2_quantile(dof, 1.75) {
            assert!(p_chi2 < 0.05, "{lr} on {dof} dof: p {p_chi2}");
        } else if lr < support::chi2_quantile(dof, 1.55) {
            assert!(p_chi2 > 0.05, "{lr} on {dof} dof: p {p_chi2}");
        }
        assert!((0.0..=1.0).contains(&p));
        assert_eq!(st["stationary"].as_bool(), Some(p > 0.05));
        assert_eq!(st["params"].as_array().unwrap().len(), 3);
        assert!((st["ranges_s"][3][1].as_f64().unwrap() - 300.0).abs() < 0.02, "{st}");
        // the piecewise model's Allan check: the same taus as the whole-record model's, and on this
        // stationary record the same Allan deviation at 0.01 s (set by R there: each quarter's ML R is
        // uncertain by about sqrt(2 / 7500) = 1.6 %, its Allan deviation by half that)
        let (pw, whole) = (&st["piecewise_allan_check"], &c["allan_check"]);
        assert_eq!(pw["checked_taus"], whole["checked_taus"], "{pw}");
        let (a0, b0) = (pw["adev_mean_rad_s"][0].as_f64().unwrap(), whole["adev_mean_rad_s"][0].as_f64().unwrap());
        assert!((a0 / b0 - 1.0).abs() < 0.02, "piecewise {a0} against the whole record's {b0}");
        assert_eq!(pw["adev_lo_rad_s"].as_array().unwrap().len(), whole["adev_lo_rad_s"].as_array().unwrap().len());
    }
    for f in mmae::pipeline::composite::figure_files() {
        // a whole PNG of the stated size
        let mut r = png::Decoder::new(std::fs::File::open(out.join(&f)).unwrap()).read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).unwrap_or_else(|e| panic!("{f}: {e}"));
        let want = if f.starts_with("models_") { mmae::plot::ALLAN_PX } else { mmae::plot::MARGINALS_PX };
        assert_eq!((info.width, info.height), want, "{f}");
        assert!(html.contains(&format!("<h3>{f}</h3>")), "{f} not in report.html");
    }
    let never = d.join("never.csv");
    let nv = never.to_str().unwrap();
    for (args, needle) in [
        (vec!["identify", fs, "--model", "wn+xx"], "--model"),
        (vec!["identify", fs, "--model", "rw+gm"], "wn"),
        (vec!["identify", fs, "--model", "wn+gm", "--model-points", "1"], "--model-points"),
        (vec!["identify", fs, "--model", "wn+gm", "--model-axes", "x,w"], "--model-axes"),
        (vec!["identify", fs, "--model", "wn+gm", "--model-axes", "z,z"], "twice"),
        (vec!["identify", fs, "--model-axes", "z"], "--model-axes"),
        (vec!["identify", fs, "--validate", "0.5"], "--validate"),
        (vec!["identify", fs, "--model", "wn+gm", "--validate", "1.5"], "--validate"),
        (vec!["identify", fs, "--model", "wn+gm", "--validate", "0.9999"], "at least 2000"),
        (vec!["simulate", "--noise-model", "wn+gm", "--theta", "1e-4,2", "--out", nv], "--theta"),
        (vec!["simulate", "--noise-model", "wn+gm", "--theta", "1e-4,-1,3", "--out", nv], "gm1_var"),
        (vec!["simulate", "--noise-model", "wn+gm", "--theta", "1e-4,1e-6,3", "--q", "1e-9", "--out", nv], "--q"),
        (vec!["simulate", "--noise-model", "wn+gm", "--theta", "1e-4,1e-6,3", "--profile", "slew", "--out", nv], "--profile"),
        (vec!["bench", "--bank", "composite", "--backends", "auto"], "--backends"),
        (vec!["bench", "--bank", "composite", "--mode", "batch"], "--mode"),
        (vec!["bench", "--bank", "composite", "--peers"], "--peers"),
        (vec!["bench", "--samples", "1e4"], "--samples"),
    ] {
        let o = mmae(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    assert!(!never.exists());
    // --model-axes: the named axes only, their figures written, the others' not
    let one = d.join("z");
    let o =
        mmae(&["identify", fs, "--model", "wn+gm", "--model-points", "12", "--model-axes", "z", "--out", one.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(one.join("summary.json")).unwrap()).unwrap();
    let axes = s["models"]["axes"].as_array().unwrap();
    assert_eq!(axes.iter().map(|a| a["axis"].as_str().unwrap()).collect::<Vec<_>>(), ["z"]);
    assert!(one.join("models_z.png").exists() && one.join("posterior_z.png").exists());
    assert!(!one.join("models_x.png").exists() && !one.join("posterior_y.png").exists() && !one.join("segments_x.png").exists());
    // and z's result is the three-axis run's z (the run is deterministic)
    let all: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let ln_z = |a: &serde_json::Value| a["candidates"].as_array().unwrap().iter().map(|c| c["ln_evidence"].as_f64()).collect::<Vec<_>>();
    assert_eq!(all["models"]["axes"][2]["axis"], "z");
    assert_eq!(ln_z(&axes[0]), ln_z(&all["models"]["axes"][2]));
    // --validate: fitted on the first half, each run model asked to predict the second half's Allan
    // deviation; the true model (a Gauss-Markov hump the paper's model cannot draw) does so better
    let o =
        mmae(&["identify", fs, "--model", "wn+gm", "--model-points", "12", "--model-axes", "x", "--validate", "0.5", "--json", "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (v["models"]["validation"]["fit_readings"].as_u64(), v["models"]["validation"]["held_out_readings"].as_u64()),
        (Some(15_000), Some(15_000))
    );
    let pred = v["models"]["axes"][0]["held_out_prediction"].as_array().unwrap();
    let of = |m: &str| pred.iter().find(|p| p["model"] == m).unwrap_or_else(|| panic!("no prediction for {m}: {pred:?}"));
    let (gm, paper) = (of("wn+gm"), of("wn+rw"));
    eprintln!("  held-out Allan: wn+gm {gm}, wn+rw {paper}");
    let taus = gm["taus"].as_u64().unwrap();
    assert!(taus >= 15 && taus == paper["taus"].as_u64().unwrap(), "{gm}");
    assert!(gm["median_abs_ln_ratio"].as_f64().unwrap() < paper["median_abs_ln_ratio"].as_f64().unwrap(), "{gm} against {paper}");
    assert!(gm["taus_inside_95"].as_u64().unwrap() as f64 >= 0.8 * taus as f64, "{gm}");
}

/// The table's rows as (key, value), a value wrapped over continuation lines joined again.
fn table_rows(out: &str) -> Vec<(String, String)> {
    let mut rows: Vec<(String, String)> = Vec::new();
    for line in out.lines() {
        let Some((k, v)) = line.split_once(" | ") else { continue };
        if k.trim().is_empty() {
            if let Some(last) = rows.last_mut() {
                last.1 = format!("{} {}", last.1, v.trim());
            }
        } else {
            rows.push((k.trim().to_string(), v.trim().to_string()));
        }
    }
    rows
}

/// Every caveat summary.json holds for an axis is on the table's verdict line, and the ones a
/// relabelled fit earns are there: a Gauss-Markov time of 1.2 samples (a term that restates the white
/// noise), and a random walk the record does not identify, with the simplest model it does.
#[test]
fn the_verdict_line_carries_every_caveat() {
    let d = support::tmpdir("composite-caveats");
    let f = d.join("fast.csv");
    let fs = f.to_str().unwrap();
    let o = mmae(&["simulate", "--noise-model", "wn+gm", "--theta", "2e-5,4e-5,0.012", "--duration", "200", "--out", fs]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = d.join("o");
    let o =
        mmae(&["identify", fs, "--model", "wn+rw+gm", "--model-axes", "x", "--segments", "0", "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let caveats: Vec<String> =
        s["models"]["axes"][0]["caveats"].as_array().unwrap().iter().map(|c| c.as_str().unwrap().to_string()).collect();
    eprintln!("  caveats: {caveats:?}");
    assert!(caveats.iter().any(|c| c.contains("gm1_tau") && c.contains("under two samples")), "{caveats:?}");
    assert!(caveats.iter().any(|c| c.contains("not identified") && c.contains("identifies fully is")), "{caveats:?}");
    let table = String::from_utf8_lossy(&o.stdout);
    let rows = table_rows(&table);
    let verdict = &rows.iter().find(|(k, _)| k == "axis x model").unwrap_or_else(|| panic!("no verdict row in {table}")).1;
    for c in &caveats {
        assert!(verdict.contains(c.as_str()), "caveat {c:?} not on the verdict line {verdict:?}");
    }
}

/// `mmae bench --bank composite` writes its table and files, one row per backend and N, for the default
/// model and a given one; bad --model and --theta are refused.
#[test]
fn bench_composite_writes_its_files() {
    let d = support::tmpdir("composite-bench");
    let out = d.join("b");
    let o = mmae(&[
        "bench",
        "--bank",
        "composite",
        "--n",
        "16,81",
        "--samples",
        "500",
        "--backends",
        "reference,cpu",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let runs = s["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    assert!(runs.iter().all(|r| r["hyp_steps_per_s"].as_f64().unwrap() > 0.0));
    assert_eq!(std::fs::read_to_string(out.join("composite.csv")).unwrap().lines().count(), 5);
    assert_eq!(s["model"], "wn+rw+gm");
    // another model, five states: N rounded to a power of its eight parameters (2^8 = 256)
    let out5 = d.join("b5");
    let o = mmae(&[
        "bench",
        "--bank",
        "composite",
        "--model",
        "wn+rw+gm+osc+ma",
        "--theta",
        "2.2e-5,7e-12,1e-8,3,2.5e-5,20.25,0.244,5e-6",
        "--n",
        "300",
        "--samples",
        "500",
        "--backends",
        "cpu",
        "--out",
        out5.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out5.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["model"], "wn+rw+gm+osc+ma");
    assert_eq!(s["runs"][0]["n"], 256);
    // refused before any work, naming the option: a model without its parameters, too few of them, and
    // a composite model for another bank
    for (args, option) in [
        (vec!["--bank", "composite", "--model", "wn+gm"], "--theta"),
        (vec!["--bank", "composite", "--model", "wn+gm", "--theta", "4e-5,1e-7"], "--theta"),
        (vec!["--bank", "composite", "--model", "wn+gm+gm+gm+gm+gm+gm"], "--model"),
        (vec!["--bank", "bias", "--model", "wn+gm"], "--model"),
    ] {
        let never = d.join("never");
        let mut all = vec!["bench", "--out", never.to_str().unwrap(), "--quiet"];
        all.extend(args.iter().copied());
        let o = mmae(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(option), "{args:?}: {err}");
        assert!(!never.exists(), "{args:?} wrote its folder");
    }
}

/// How far the maximum-likelihood estimator is from the Cramer-Rao bound on the Monte Carlo's model
/// (run by hand, ~11 s a seed at 1e6 readings on 2 cores):
/// `cargo test --release --test composite -- --ignored ml_efficiency --nocapture`
/// (MMAE_EFF_SEEDS, default 100; MMAE_EFF_FIRST, default 1; MMAE_EFF_SAMPLES, default 1e6; MMAE_EFF_THETA,
/// the wn+rw+gm values R,Q,var,tau at 100 Hz, default `monte_carlo`'s 4e-5,1e-11,1e-7,20). Per seed the
/// exact ML fit of the true wn+rw+gm; over the seeds, per parameter:
/// the RMS error of ln theta_ML over the CRB at the truth (Whittle's expected information,
/// [`Model::whittle_crb_ln_sd`]), with its 95 % range for an efficient estimator (chi-square on the
/// seeds), and the median of the ML's own CRB (the inverse observed information, what the bank's
/// posterior spread follows) over Whittle's at the ML point. Asserts the latter within 10 % of 1 at
/// n >= 1e6: the likelihood's curvature is the expected information's, so the posterior's width is the
/// bound's (what the estimator's scatter does beyond it is what this test prints).
#[test]
#[ignore]
fn ml_efficiency() {
    use mmae::pipeline::composite::ml_fit;
    let var = |k: &str, d: f64| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok()).unwrap_or(d);
    let (seeds, first, n) = (var("MMAE_EFF_SEEDS", 100.0) as u64, var("MMAE_EFF_FIRST", 1.0) as u64, var("MMAE_EFF_SAMPLES", 1e6) as usize);
    let truth = Model::parse("wn+rw+gm").unwrap();
    let theta: Vec<f64> = std::env::var("MMAE_EFF_THETA")
        .ok()
        .map(|v| v.split(',').map(|x| x.trim().parse::<f64>().expect("MMAE_EFF_THETA: four numbers R,Q,var,tau")).collect())
        .unwrap_or_else(|| vec![4e-5, 1e-11, 1e-7, 20.0]);
    assert_eq!(theta.len(), 4, "MMAE_EFF_THETA: four numbers R,Q,var,tau");
    let crb = truth.whittle_crb_ln_sd(&theta, 0.01, n).expect("identifiable");
    let mut err2 = [0.0f64; 4];
    let mut curvature: Vec<Vec<f64>> = vec![Vec::new(); 4];
    for seed in first..first + seeds {
        let z = simulate_axis(&truth, &theta, 0.01, n, seed, 0);
        let ml = ml_fit(&truth, &z, 0.01, 1e-2, false);
        let at_ml = truth.whittle_crb_ln_sd(&ml.theta, 0.01, n).expect("identifiable at the ML point");
        let mut line = format!("seed {seed} ({:.1} s):", ml.seconds);
        for d in 0..4 {
            let e = (ml.theta[d].ln() - theta[d].ln()) / crb[d];
            err2[d] += e * e;
            curvature[d].push(ml.ln_sd[d] / at_ml[d]);
            line += &format!(" {} {e:+.2} CRB (own CRB / Whittle's {:.3})", truth.params(0.01)[d].name, ml.ln_sd[d] / at_ml[d]);
        }
        eprintln!("{line}");
    }
    // an efficient, unbiased estimator: sum of e^2 ~ chi-square(seeds), so RMS in
    // sqrt(chi2_{0.025, 0.975} / seeds) ~ 1 -+ 1.96 / sqrt(2 seeds)
    let half = 1.96 / (2.0 * seeds as f64).sqrt();
    eprintln!(
        "n = {n}, {seeds} seeds; CRB at the truth (ln theta): {crb:.4?}; an efficient estimator's RMS / CRB in {:.2}-{:.2} (95 %)",
        1.0 - half,
        1.0 + half
    );
    for d in 0..4 {
        curvature[d].sort_by(f64::total_cmp);
        let median = curvature[d][curvature[d].len() / 2];
        eprintln!(
            "  {}: RMS error / CRB {:.3}; median own CRB / Whittle's at the ML point {median:.3}",
            truth.params(0.01)[d].name,
            (err2[d] / seeds as f64).sqrt()
        );
        if n >= 1_000_000 {
            assert!(
                (median - 1.0).abs() < 0.10,
                "{}: the ML's curvature is {median} of the expected information's",
                truth.params(0.01)[d].name
            );
        }
    }
}
