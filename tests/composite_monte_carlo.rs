//! The composite models' Monte Carlo: model choice and posterior spread over 30 seeds of a wn+rw+gm record
//! (run by hand: `monte_carlo`, ignored), its seeds file (`docs/monte_carlo_seeds.csv`: written, read back,
//! bad rows refused) and the targets asserted on the pooled rows.
use mmae_core::bank::Backend;
use mmae_core::model::composite::{simulate_axis, Model};

/// Monte Carlo of the composite models' target (run by hand: 3.5-25 minutes per seed on 2 cores since contenders are
/// refined before the choice, 1,271 s for seed 22 with the twelve-member catalogue; hours for 30):
/// `cargo test --release --test composite_monte_carlo -- --ignored monte_carlo --nocapture`
/// (MMAE_MC_SEEDS, default 30; MMAE_MC_FIRST, the first seed, default 1; MMAE_MC_SAMPLES, default 1e6;
/// MMAE_MC_PROGRESS set: each stage's progress lines on stderr, labelled with the seed). wn+rw+gm at 100 Hz with R 4e-5
/// (N 2.2 deg/sqrt(h), the ADIS16405's), Q 1e-11 (K 390 deg/h/sqrt(h)) and a Gauss-Markov term of
/// 316 urad/s with tau 20 s: values where each component rules the Allan deviation somewhere in the
/// record, so the model is identifiable (in a development run with the ADIS16405's own K of 150 and a
/// 100 s term, the random walk and a slower Gauss-Markov term were not distinguishable in 1e6 readings:
/// wn+gm and wn+rw+gm within 0.1 nats of evidence).
/// The final banks have 10 points per parameter (1e4 hypotheses; spacing 0.9 posterior sigmas, where
/// the grid moments of a Gaussian are exact to 1e-8). Prints per seed the chosen
/// and the highest-evidence model and each parameter's error in posterior sigmas; asserts the targets:
/// the true model chosen in >= 90 % of seeds, every parameter's RMS error within 1.2x its mean reported
/// posterior spread (over the seeds where the true model was chosen).
///
/// With MMAE_MC_RECORD=FILE each seed's outcome is appended to FILE as a row of the seeds file
/// ([`SeedRow`]; the header is written when the file is new), tagged with MMAE_MC_TAG or else `git
/// describe --always --dirty` at run time, so a 30-seed run may be made in pieces and pooled by
/// [`monte_carlo_pooled`].
#[test]
#[ignore]
fn monte_carlo() {
    use mmae::pipeline::composite::{select, Options};
    let seeds: u64 = std::env::var("MMAE_MC_SEEDS").ok().and_then(|v| v.parse().ok()).unwrap_or(30);
    // the first seed (to continue an interrupted run; the targets are asserted only over a whole run)
    let first: u64 = std::env::var("MMAE_MC_FIRST").ok().and_then(|v| v.parse().ok()).unwrap_or(1);
    let n: usize = std::env::var("MMAE_MC_SAMPLES").ok().and_then(|v| v.parse::<f64>().ok()).map_or(1_000_000, |v| v as usize);
    let record = std::env::var_os("MMAE_MC_RECORD").map(std::path::PathBuf::from);
    let tag = std::env::var("MMAE_MC_TAG").unwrap_or_else(|_| git_describe());
    let truth = Model::parse("wn+rw+gm").unwrap();
    let models: Vec<Model> = mmae_core::model::composite::catalogue();
    let progress = std::env::var_os("MMAE_MC_PROGRESS").is_some();
    // MMAE_MC_EVIDENCE=whittle: the Whittle lattices' path (`--model-evidence whittle`, its rows in
    // docs/monte_carlo_seeds_fast.csv); default the exact path (docs/monte_carlo_seeds.csv)
    let whittle = std::env::var("MMAE_MC_EVIDENCE").is_ok_and(|v| v == "whittle");
    let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: Some(10), progress, screen: true, whittle };
    let mut rows = Vec::new();
    for seed in first..first + seeds {
        let t0 = std::time::Instant::now();
        let z = simulate_axis(&truth, &MC_THETA, 0.01, n, seed, 0);
        let sel = {
            let _scope = mmae::progress::Scope::enter(&format!("seed {seed}"));
            select(&models, None, &z, 0.01, &opt).unwrap()
        };
        let f = sel.chosen();
        let best = &sel.candidates[sel.evidence_best].model;
        let nan = [f64::NAN; 4];
        let mut row = SeedRow {
            seed,
            tag: tag.clone(),
            samples: n,
            chosen: f.model.name(),
            highest_evidence: best.name(),
            probability: sel.candidates[sel.chosen].probability,
            seconds: t0.elapsed().as_secs_f64(),
            mean: nan,
            sd: nan,
            ln_mean: nan,
            ln_sd: nan,
        };
        let mut line = format!("seed {seed}: chosen {} (P {:.3}), highest evidence {best}", f.model, row.probability);
        if f.model == truth {
            for (d, p) in f.params.iter().enumerate() {
                (row.mean[d], row.sd[d], row.ln_mean[d], row.ln_sd[d]) = (p.mean, p.std, p.ln_mean, p.ln_std);
                line += &format!(", {} {:+.2} sd", p.param.name, (p.mean - MC_THETA[d]) / p.std);
            }
        }
        let (ml_s, bank_s): (f64, f64) = sel
            .candidates
            .iter()
            .map(|c| (c.ml.seconds, c.fit.as_ref().map_or(0.0, |f| f.bank_seconds)))
            .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
        eprintln!(
            "{line} ({:.0} s: ML fits {ml_s:.0} s, banks {bank_s:.0} s; final grid {}, {} runs); on the sampled evidence: {}",
            row.seconds, f.layout, f.runs, sel.candidates[sel.chosen_if_sampled].model
        );
        // each candidate's evidence and what its grid left unresolved (the ranking pass's, and the
        // chosen model's final pass)
        for c in sel.candidates.iter() {
            let whittle = c.whittle.as_ref().map_or("no Whittle lattice".into(), |w| {
                format!("Whittle lattice {:.2} (all identified {})", w.ln_evidence, w.all_identified())
            });
            match &c.fit {
                Some(g) => {
                    let ranked_rotated = g.earlier.first().map_or(g.grid.is_none(), |e| e.rotated);
                    eprintln!(
                        "    {} ln Z {:.2}, all identified {}, ranking grid {}, unresolved [{}]; sampled {}; {whittle}, {:+.2} from the exact",
                        c.model,
                        g.ln_evidence,
                        g.all_identified(),
                        if ranked_rotated { "rotated" } else { "axis-aligned" },
                        g.unresolved.join(", "),
                        g.sampled.as_ref().map_or("-".into(), |e| e.words(g.ln_evidence)),
                        c.whittle.as_ref().map_or(f64::NAN, |w| w.ln_evidence - g.ln_evidence)
                    );
                }
                None => eprintln!("    {} not run: ML {:.2}; {whittle}", c.model, c.ml.ln_l),
            }
        }
        if let Some(path) = &record {
            append_row(path, &row);
        }
        rows.push(row);
    }
    assert_monte_carlo_targets(rows.len(), monte_carlo_summary(&rows, n));
}

/// The Monte Carlo's truth: wn+rw+gm with R 4e-5, Q 1e-11, Gauss-Markov variance 1e-7 and tau 20 s
/// (see [`monte_carlo`]).
const MC_THETA: [f64; 4] = [4e-5, 1e-11, 1e-7, 20.0];

/// One Monte Carlo seed's outcome: one row of the seeds file, in this field order (CSV with a header).
/// The posterior mean and sd of each parameter (natural units, then ln theta) are NaN (empty) where
/// the true model was not chosen.
#[derive(Debug, Clone, PartialEq)]
struct SeedRow {
    seed: u64,
    /// The code that ran it (MMAE_MC_TAG, else `git describe --always --dirty`).
    tag: String,
    samples: usize,
    chosen: String,
    highest_evidence: String,
    /// The chosen model's posterior probability.
    probability: f64,
    seconds: f64,
    mean: [f64; 4],
    sd: [f64; 4],
    ln_mean: [f64; 4],
    ln_sd: [f64; 4],
}

const SEED_HEADER: &str = "seed,tag,samples,chosen,highest_evidence,probability,seconds,\
mean_r,mean_q,mean_gm_var,mean_gm_tau,sd_r,sd_q,sd_gm_var,sd_gm_tau,\
ln_mean_r,ln_mean_q,ln_mean_gm_var,ln_mean_gm_tau,ln_sd_r,ln_sd_q,ln_sd_gm_var,ln_sd_gm_tau";

impl SeedRow {
    fn to_csv(&self) -> String {
        let num = |v: f64| if v.is_finite() { format!("{v:e}") } else { String::new() };
        let mut f = vec![
            self.seed.to_string(),
            self.tag.clone(),
            self.samples.to_string(),
            self.chosen.clone(),
            self.highest_evidence.clone(),
            num(self.probability),
            format!("{:.1}", self.seconds),
        ];
        for a in [&self.mean, &self.sd, &self.ln_mean, &self.ln_sd] {
            f.extend(a.iter().map(|&v| num(v)));
        }
        f.join(",")
    }

    /// Parses one row; `at` names the file and line for the error.
    fn parse(line: &str, at: &str) -> Result<SeedRow, String> {
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != 23 {
            return Err(format!("{at}: {} fields, expected 23 ({SEED_HEADER})", f.len()));
        }
        let num = |i: usize| -> Result<f64, String> {
            if f[i].is_empty() {
                return Ok(f64::NAN);
            }
            f[i].parse::<f64>()
                .map_err(|_| format!("{at}: field {} is not a number: {:?}", SEED_HEADER.split(',').nth(i).unwrap_or("?"), f[i]))
        };
        let four = |o: usize| -> Result<[f64; 4], String> { Ok([num(o)?, num(o + 1)?, num(o + 2)?, num(o + 3)?]) };
        Ok(SeedRow {
            seed: f[0].parse().map_err(|_| format!("{at}: field seed is not an integer: {:?}", f[0]))?,
            tag: f[1].to_string(),
            samples: f[2].parse().map_err(|_| format!("{at}: field samples is not an integer: {:?}", f[2]))?,
            chosen: f[3].to_string(),
            highest_evidence: f[4].to_string(),
            probability: num(5)?,
            seconds: num(6)?,
            mean: four(7)?,
            sd: four(11)?,
            ln_mean: four(15)?,
            ln_sd: four(19)?,
        })
    }
}

fn git_describe() -> String {
    std::process::Command::new("git")
        .args(["describe", "--always", "--dirty"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map_or_else(|| "unknown".to_string(), |o| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// Appends `row` to the seeds file at `path`, with the header first if the file is new or empty.
fn append_row(path: &std::path::Path, row: &SeedRow) {
    use std::io::Write;
    let new = std::fs::metadata(path).map_or(true, |m| m.len() == 0);
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    if new {
        writeln!(f, "{SEED_HEADER}").unwrap();
    }
    writeln!(f, "{}", row.to_csv()).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

/// Reads a seeds file: every row parsed, no seed twice, one record length.
fn read_seeds(path: &std::path::Path) -> Result<Vec<SeedRow>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    match lines.next() {
        Some((_, h)) if h.trim() == SEED_HEADER => {}
        _ => return Err(format!("{}: line 1: expected the header {SEED_HEADER}", path.display())),
    }
    let mut rows: Vec<SeedRow> = Vec::new();
    for (i, l) in lines {
        let at = format!("{}: line {}", path.display(), i + 1);
        let r = SeedRow::parse(l, &at)?;
        if let Some(o) = rows.iter().find(|o| o.seed == r.seed) {
            return Err(format!("{at}: seed {} again (first with tag {})", r.seed, o.tag));
        }
        if let Some(o) = rows.first().filter(|o| o.samples != r.samples) {
            return Err(format!("{at}: {} samples, but the first row has {}", r.samples, o.samples));
        }
        rows.push(r);
    }
    Ok(rows)
}

/// Asserts the Monte Carlo targets on `summary`, [`monte_carlo_summary`]'s outcome over `seeds`
/// seeds: the true model chosen in >= 90 % of them, and every parameter's RMS error within 1.2x its
/// mean reported posterior spread over the seeds where it was chosen.
fn assert_monte_carlo_targets(seeds: usize, summary: (usize, [f64; 4])) {
    let (chosen_ok, ratio) = summary;
    assert!(chosen_ok as f64 >= 0.9 * seeds as f64, "true model chosen in {chosen_ok}/{seeds}");
    for (d, r) in ratio.iter().enumerate() {
        assert!(*r <= 1.2, "parameter {d}: RMS error {r:.3} times the mean posterior spread");
    }
}

/// Prints the Monte Carlo's outcome over `rows`; returns the seeds that chose the true model and each
/// parameter's RMS error over its mean posterior spread (natural units).
fn monte_carlo_summary(rows: &[SeedRow], n: usize) -> (usize, [f64; 4]) {
    let truth = Model::parse("wn+rw+gm").unwrap();
    let seeds = rows.len();
    let chosen_ok = rows.iter().filter(|r| r.chosen == truth.name()).count();
    let evidence_ok = rows.iter().filter(|r| r.highest_evidence == truth.name()).count();
    eprintln!("true model chosen in {chosen_ok}/{seeds} seeds; highest evidence in {evidence_ok}/{seeds}");
    let hit: Vec<&SeedRow> = rows.iter().filter(|r| r.chosen == truth.name()).collect();
    // (mean, sd) of parameter d per seed where it is recorded (rows rebuilt from a log may lack ln theta)
    let pairs = |d: usize, ln: bool| -> Vec<(f64, f64)> {
        hit.iter()
            .map(|r| if ln { (r.ln_mean[d], r.ln_sd[d]) } else { (r.mean[d], r.sd[d]) })
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect()
    };
    let rms = |d: usize, ln: bool| {
        let want = if ln { MC_THETA[d].ln() } else { MC_THETA[d] };
        let p = pairs(d, ln);
        (p.iter().map(|(m, _)| (m - want).powi(2)).sum::<f64>() / p.len() as f64).sqrt()
    };
    let mean_sd = |d: usize, ln: bool| {
        let p = pairs(d, ln);
        p.iter().map(|(_, s)| s).sum::<f64>() / p.len() as f64
    };
    if let Some(d) = (0..4).find(|&d| pairs(d, true).len() < hit.len()) {
        eprintln!("(ln theta recorded for {} of the {} seeds)", pairs(d, true).len(), hit.len());
    }
    assert!(hit.iter().all(|r| r.mean.iter().chain(&r.sd).all(|v| v.is_finite())), "a seed that chose the true model lacks its posterior");
    // the Cramer-Rao bound at the truth (Whittle's expected information): what the posterior's spread
    // should come to, and the floor of the estimator's scatter
    let crb = truth.whittle_crb_ln_sd(&MC_THETA, 0.01, n).expect("the true model is identifiable");
    // two other readings of "within 1.2x the reported spread", printed beside the target's (RMS error over
    // the mean spread): over the RMS spread (a calibrated posterior's squared error averages to its
    // variance, so where the spread varies between seeds the mean spread is the smaller by Jensen), and
    // the RMS over seeds of each seed's error in its own spreads
    let other = |d: usize, ln: bool| {
        let want = if ln { MC_THETA[d].ln() } else { MC_THETA[d] };
        let p = pairs(d, ln);
        let rms_sd = (p.iter().map(|(_, s)| s * s).sum::<f64>() / p.len() as f64).sqrt();
        let z = (p.iter().map(|(m, s)| ((m - want) / s).powi(2)).sum::<f64>() / p.len() as f64).sqrt();
        (rms(d, ln) / rms_sd, z)
    };
    for (d, crb) in crb.iter().enumerate() {
        let (r, sd, r_ln, sd_ln) = (rms(d, false), mean_sd(d, false), rms(d, true), mean_sd(d, true));
        let ((q, z), (q_ln, z_ln)) = (other(d, false), other(d, true));
        eprintln!(
            "parameter {d}: RMS error {r:.3e}, mean posterior sd {sd:.3e}, ratio {:.3} (over the RMS sd {q:.3}, RMS of error / own sd {z:.3}); in ln theta: RMS {r_ln:.3}, mean sd {sd_ln:.3}, ratio {:.3} ({q_ln:.3}, {z_ln:.3}), CRB at the truth {crb:.4} (RMS / CRB {:.3})",
            r / sd,
            r_ln / sd_ln,
            r_ln / crb
        );
    }
    (chosen_ok, std::array::from_fn(|d| rms(d, false) / mean_sd(d, false)))
}

/// The 30-seed Monte Carlo pooled from a seeds file written in pieces by [`monte_carlo`]
/// (MMAE_MC_POOL=FILE, default docs/monte_carlo_seeds.csv, the exact path's rows): prints each tag's seeds and the outcome
/// over them, refuses fewer than 30 seeds, then asserts the targets. Rows from different tags pool only where the
/// commits between them changed no method (the closing notes say which), so the tags are printed.
#[test]
#[ignore]
fn monte_carlo_pooled() {
    let path = std::env::var_os("MMAE_MC_POOL")
        .map_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/monte_carlo_seeds.csv"), std::path::PathBuf::from);
    let rows = read_seeds(&path).unwrap_or_else(|e| panic!("{e}"));
    let mut tags: Vec<&str> = rows.iter().map(|r| r.tag.as_str()).collect();
    tags.sort();
    tags.dedup();
    for t in tags {
        let s: Vec<String> = rows.iter().filter(|r| r.tag == t).map(|r| r.seed.to_string()).collect();
        eprintln!("tag {t}: seeds {}", s.join(", "));
    }
    let n = rows.first().map_or(0, |r| r.samples);
    let summary = monte_carlo_summary(&rows, n);
    assert!(rows.len() >= 30, "{}: {} seeds, the target needs 30", path.display(), rows.len());
    assert_monte_carlo_targets(rows.len(), summary);
}

/// The Whittle lattices' evidence path (`--model-evidence whittle`) against the exact path on the Monte Carlo's 30 seeds:
/// the rows each wrote (`docs/monte_carlo_seeds_fast.csv`, `docs/monte_carlo_seeds.csv`; same seeds,
/// model and length). The true model chosen in at least 29 of 30 by the fast path, and where both chose
/// the same model, its posterior mean of every parameter within 2 % of the exact path's posterior sd and
/// its sd within 2 % of it. While fewer than 30 rows are written (the file is made in pieces) the rows
/// there are checked the same way, each one choosing the true model, and the test says how many are missing.
#[test]
fn fast_evidence_rows_match_the_exact_rows() {
    let docs = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs");
    let fast_path = docs.join("monte_carlo_seeds_fast.csv");
    if !fast_path.exists() {
        eprintln!("skipped: {} not written yet", fast_path.display());
        return;
    }
    let exact = read_seeds(&docs.join("monte_carlo_seeds.csv")).unwrap_or_else(|e| panic!("{e}"));
    let fast = read_seeds(&fast_path).unwrap_or_else(|e| panic!("{e}"));
    if fast.len() < 30 {
        eprintln!("{}: {} of the validation's 30 seeds written so far", fast_path.display(), fast.len());
    }
    let truth = Model::parse("wn+rw+gm").unwrap().name();
    let (mut same, mut worst_mean, mut worst_sd) = (0, 0.0f64, 0.0f64);
    for f in &fast {
        let e = exact.iter().find(|e| e.seed == f.seed).unwrap_or_else(|| panic!("seed {} has no exact row", f.seed));
        assert_eq!(e.samples, f.samples, "seed {}: record lengths differ", f.seed);
        if e.chosen != f.chosen {
            eprintln!("seed {}: exact chose {}, fast {}", f.seed, e.chosen, f.chosen);
            continue;
        }
        same += 1;
        if f.chosen != truth {
            continue;
        }
        for d in 0..4 {
            let (dm, ds) = ((f.mean[d] - e.mean[d]).abs() / e.sd[d], (f.sd[d] - e.sd[d]).abs() / e.sd[d]);
            (worst_mean, worst_sd) = (worst_mean.max(dm), worst_sd.max(ds));
            assert!(
                dm <= 0.02 && ds <= 0.02,
                "seed {} parameter {d}: mean {} vs {}, sd {} vs {}",
                f.seed,
                f.mean[d],
                e.mean[d],
                f.sd[d],
                e.sd[d]
            );
        }
    }
    let ok = fast.iter().filter(|r| r.chosen == truth).count();
    let t_fast: f64 = fast.iter().map(|r| r.seconds).sum();
    let t_exact: f64 = exact.iter().filter(|e| fast.iter().any(|f| f.seed == e.seed)).map(|e| e.seconds).sum();
    eprintln!(
        "Whittle path: true model chosen in {ok} of {}; the same choice as the exact path in {same}; posterior means within {:.2} % and sds within {:.2} % of the exact sd; {t_fast:.0} s against the exact rows' {t_exact:.0} s for the same seeds",
        fast.len(),
        100.0 * worst_mean,
        100.0 * worst_sd
    );
    let allowed = fast.len() / 30;
    assert!(ok + allowed >= fast.len(), "true model chosen in {ok} of {}", fast.len());
}

/// The seeds file's rows survive a write and a read, and a bad file is refused with its line and field.
#[test]
fn seeds_file_round_trips_and_refuses_bad_rows() {
    let dir = std::env::temp_dir().join(format!("mmae-seeds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("seeds.csv");
    let _ = std::fs::remove_file(&path);
    let a = SeedRow {
        seed: 3,
        tag: "abc1234".into(),
        samples: 1_000_000,
        chosen: "wn+rw+gm".into(),
        highest_evidence: "wn+gm+gm".into(),
        probability: 0.314,
        seconds: 812.4,
        mean: [4.01e-5, 1.2e-11, 9.5e-8, 21.5],
        sd: [5.6e-8, 2.3e-12, 1.7e-8, 4.9],
        ln_mean: [-10.13, -25.1, -16.2, 3.07],
        ln_sd: [1e-3, 0.28, 0.14, 0.18],
    };
    let b = SeedRow {
        seed: 4,
        chosen: "wn+gm+gm".into(),
        mean: [f64::NAN; 4],
        sd: [f64::NAN; 4],
        ln_mean: [f64::NAN; 4],
        ln_sd: [f64::NAN; 4],
        ..a.clone()
    };
    append_row(&path, &a);
    append_row(&path, &b);
    let back = read_seeds(&path).unwrap();
    assert_eq!(back[0], a);
    assert_eq!((back[1].seed, back[1].chosen.as_str()), (4, "wn+gm+gm"));
    assert!(back[1].mean.iter().chain(&back[1].ln_sd).all(|v| v.is_nan()));
    append_row(&path, &a);
    let e = read_seeds(&path).unwrap_err();
    assert!(e.contains("line 4") && e.contains("seed 3 again"), "{e}");
    std::fs::write(&path, format!("{SEED_HEADER}\n{}\n", a.to_csv().replacen("812.4", "fast", 1))).unwrap();
    let e = read_seeds(&path).unwrap_err();
    assert!(e.contains("line 2") && e.contains("field seconds"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
