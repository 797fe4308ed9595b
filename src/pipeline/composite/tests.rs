//! Tests of the composite identification against independent computations.
use super::choice::{fit_model, select, stepping_stones};
use super::evidence;
use super::grid::{analyse, Analysis};
use super::ml::{ln_prior, ml_fit, nested_start, MlFit};
use super::options::{default_points, Options, GRID_BUDGET, MAX_RUNS, RANK_BUDGET};
use super::posterior::{quantile, Agreement, Identified, ModelFit, AGREE_NATS};
use super::report::{fit_json, param_words};
use super::rotated::bound_mass;
use mmae_core::bank::composite::filter;
use mmae_core::bank::composite::{self as cb, NdGrid};
use mmae_core::bank::Backend;
use mmae_core::model::composite::simulate_axis;
use mmae_core::model::composite::Model;
use serde_json::json;

/// A brute-force integral for the evidence tests: the bank on a fine axis-aligned log grid over
/// `ranges` (`n` per parameter), its posterior analysis, and its ln Z (the rectangle rule, each
/// cell's prior mass prod_d h_d / W_d), with the grid.
fn fine_integral(m: &Model, z: &[f64], dt: f64, ranges: &[(f64, f64)], n: usize) -> (NdGrid, Analysis, f64) {
    let g = NdGrid::log_spaced(ranges, &vec![n; ranges.len()]).unwrap();
    let ll = cb::run(Backend::Cpu, m, &g, z, dt, 1e-2, &|_| {}).unwrap().log_likelihood;
    let a = analyse(&g, &ll);
    let params = m.params(dt);
    let ln_z = a.ln_sum + (0..ranges.len()).map(|d| (g.ln_step(d) / (ln_prior(&params[d]).1 - ln_prior(&params[d]).0)).ln()).sum::<f64>();
    (g, a, ln_z)
}

/// The record three tests share: the paper's model at R 1e-4 (rad/s)^2, Q 1e-9 (rad/s)^2 per step,
/// 2e4 readings at 100 Hz (seed 5), with CPU options and its ML fit.
fn paper_record() -> (Model, [f64; 2], Vec<f64>, Options, MlFit) {
    let m = Model::paper();
    let theta = [1e-4, 1e-9];
    let z = simulate_axis(&m, &theta, 0.01, 20_000, 5, 0);
    let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: None, progress: false, screen: true, whittle: false };
    let ml = ml_fit(&m, &z, 0.01, 1e-2, false);
    (m, theta, z, opt, ml)
}

/// ML +- `k` CRB sigmas in each ln theta, as ranges in natural units.
fn ml_box(ml: &MlFit, k: f64) -> Vec<(f64, f64)> {
    ml.theta.iter().zip(&ml.ln_sd).map(|(v, sd)| ((v.ln() - k * sd).exp(), (v.ln() + k * sd).exp())).collect()
}

/// The ranges (natural units) a fit's hypotheses cover in each ln theta, two CRB sigmas beyond,
/// inside the prior.
fn lattice_extent(fit: &ModelFit, dt: f64) -> Vec<(f64, f64)> {
    let params = fit.model.params(dt);
    (0..params.len())
        .map(|d| {
            let (a, b) = fit.points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p[d].ln()), b.max(p[d].ln())));
            let (plo, phi) = ln_prior(&params[d]);
            ((a - 2.0 * fit.ml.ln_sd[d]).max(plo).exp(), (b + 2.0 * fit.ml.ln_sd[d]).min(phi).exp())
        })
        .collect()
}

/// A nested start has the sub-model's likelihood: within 0.05 nats where the extra components are
/// negligible, within 0.5 nats where a Gauss-Markov term of tau 1e4 s stands in for a random walk on
/// a 300 s record; models that do not nest get none.
#[test]
fn nested_starts_keep_the_sub_models_likelihood() {
    let dt = 0.01;
    let sub = Model::parse("wn+rw+gm").unwrap();
    let theta = [1e-4, 1e-10, 1e-6, 2.0];
    let z = simulate_axis(&sub, &theta, dt, 30_000, 8, 0);
    let ll = |m: &Model, t: &[f64]| filter::log_likelihood_fast(&m.state_space(t, dt), &z, 1e-2);
    let base = ll(&sub, &theta);
    for (name, tol) in
        [("wn+rw+gm+ma", 0.05), ("wn+rw+gm+gm", 0.05), ("wn+rw+gm+osc", 0.05), ("wn+gm+gm", 0.5), ("wn+gm+gm+ma", 0.5), ("wn+rw+osc", 0.05)]
    {
        let m = Model::parse(name).unwrap();
        let start = nested_start(&m, &sub, &theta, dt).unwrap_or_else(|| panic!("{name} nests wn+rw+gm"));
        assert_eq!(start.len(), m.dim());
        let v = ll(&m, &start);
        eprintln!("{name}: ln L {v:.4} at the nested start, {base:.4} at the sub-model's point");
        assert!((v - base).abs() < tol, "{name}: {v} vs {base}");
    }
    for name in ["wn+gm", "wn+rw+qn", "wn+rw"] {
        assert!(nested_start(&Model::parse(name).unwrap(), &sub, &theta, dt).is_none(), "{name} does not nest wn+rw+gm");
    }
}

/// A forced model's ML fit starts from the catalogue members it nests (`stepping_stones`), in order
/// of dimension, as `auto`'s would: its ML is at least each stone's own (0.05 nats: the negligible
/// extra components), and only the forced model and the paper's are candidates.
#[test]
fn a_forced_model_starts_from_the_catalogue_members_it_nests() {
    let dt = 0.01;
    let truth = Model::parse("wn+gm+gm").unwrap();
    let z = simulate_axis(&truth, &[1e-4, 1e-6, 0.5, 3e-7, 20.0], dt, 8_000, 4, 0);
    let forced = Model::parse("wn+rw+gm+gm").unwrap();
    let models = vec![forced.clone(), Model::paper()];
    let names = |v: &[Model]| v.iter().map(|m| m.name()).collect::<Vec<_>>();
    assert_eq!(names(&stepping_stones(&forced, &models, dt)), ["wn+gm", "wn+rw+gm", "wn+gm+gm"]);
    assert!(stepping_stones(&Model::paper(), &[Model::paper()], dt).is_empty());
    let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: None, progress: false, screen: true, whittle: false };
    let sel = select(&models, Some(&forced), &z, dt, &opt).unwrap();
    assert_eq!(sel.candidates.len(), 2);
    let c = &sel.candidates[sel.chosen];
    assert_eq!(c.model, forced);
    assert_eq!(c.ml.nested_from, ["wn+rw", "wn+gm", "wn+rw+gm", "wn+gm+gm"]);
    let own = ml_fit(&truth, &z, dt, 1e-2, false);
    eprintln!("forced ML {:.4}, wn+gm+gm's own {:.4}", c.ml.ln_l, own.ln_l);
    assert!(c.ml.ln_l >= own.ln_l - 0.05, "forced ML {} below the nested model's {}", c.ml.ln_l, own.ln_l);
}

/// White noise alone, which no catalogue member nests without a component the record cannot see:
/// every candidate leaves a parameter unidentified, their evidences tie within ln 20 (each extra
/// component's Occam factor is its prior's share where it is harmless, which the data do not decide),
/// and the choice falls to the fewest unidentified parameters: the paper's model, its walk bounded
/// above. Two records of 2e4 readings (R 2.5e-5 (rad/s)^2) against wn+rw, wn+gm, wn+rw+gm, wn+gm+gm; before
/// this rule (the fully identified first, then the highest evidence) the first chose wn+gm+gm.
#[test]
fn on_white_noise_the_fewest_unidentified_parameters_are_chosen() {
    let dt = 0.01;
    let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: None, progress: false, screen: true, whittle: false };
    let models: Vec<Model> = ["wn+rw", "wn+gm", "wn+rw+gm", "wn+gm+gm"].iter().map(|m| Model::parse(m).unwrap()).collect();
    for seed in 0..2 {
        let z = simulate_axis(&Model::parse("wn+gm").unwrap(), &[2.5e-5, 1e-14, 1.0], dt, 20_000, 8100 + seed, 0);
        let sel = select(&models, None, &z, dt, &opt).unwrap();
        let words: Vec<String> = sel
            .candidates
            .iter()
            .map(|c| {
                c.fit.as_ref().map_or(format!("{} skipped", c.model), |f| {
                    let ids: Vec<String> = f.params.iter().map(|p| format!("{} {:?}", p.param.name, p.identified)).collect();
                    format!("{} ln Z {:.2}, {} unidentified ({})", c.model, f.ln_evidence, f.unidentified(), ids.join(", "))
                })
            })
            .collect();
        eprintln!(
            "seed {seed}: chosen {}, highest evidence {}: {}",
            sel.chosen().model,
            sel.candidates[sel.evidence_best].model,
            words.join("; ")
        );
        let f = sel.chosen();
        assert_eq!(f.model, Model::paper(), "seed {seed}");
        assert!(matches!(f.params[1].identified, Identified::UpperBound(_)), "seed {seed}: Q {:?}", f.params[1].identified);
        assert_eq!(f.params[0].identified, Identified::Yes);
    }
}

#[test]
fn default_points_stay_in_budget() {
    assert_eq!(default_points(2, GRID_BUDGET), 64);
    assert_eq!(default_points(4, GRID_BUDGET), 16);
    assert_eq!(default_points(6, GRID_BUDGET), 6);
    assert_eq!(default_points(4, RANK_BUDGET), 8);
    for d in 1..=7 {
        assert!(default_points(d, GRID_BUDGET).pow(d as u32) <= GRID_BUDGET.max(4usize.pow(d as u32)));
    }
}

/// The evidence by importance sampling ([`evidence`]) equals the brute-force integral of
/// [`evidence_equals_a_fine_integral`] within four of its standard errors (the estimator is
/// unbiased in Z; its logarithm's bias, se^2 / 2, is far below that), and agrees with the grid.
#[test]
fn sampled_evidence_equals_a_fine_integral() {
    let (m, _, z, opt, ml) = paper_record();
    let fit = fit_model(&m, &z, 0.01, &opt, ml.clone(), 24, None).unwrap();
    let (_, _, fine) = fine_integral(&m, &z, 0.01, &ml_box(&ml, 12.0), 400);
    let e = evidence::sampled_evidence(&fit, &z, 0.01, opt.p0, evidence::DRAWS, false);
    eprintln!("sampled ln Z {:.4} +- {:.4} (ESS {:.0}), fine {fine:.4}, grid {:.4}", e.ln_z, e.se, e.ess, fit.ln_evidence);
    assert!((e.ln_z - fine).abs() < 4.0 * e.se, "sampled {} +- {} vs fine {fine}", e.ln_z, e.se);
    assert!(e.se < 0.05 && e.ess > 200.0, "se {} ESS {}", e.se, e.ess);
    assert_eq!(e.agreement(fit.ln_evidence), Agreement::Agrees);
    // the same draws on a rerun (seeded)
    assert_eq!(evidence::sampled_evidence(&fit, &z, 0.01, opt.p0, evidence::DRAWS, false).ln_z, e.ln_z);
}

/// A grid whose posterior lies off the likelihood's peak (its moments moved 30 CRB sigmas, its ln Z
/// lowered by 50 nats, as a grid that missed the mass would report) is flagged: the sampler's ML
/// component still finds the evidence, so it does not lean on the grid it checks; and a grid ln Z
/// 50 nats high is flagged the other way.
#[test]
fn a_grid_that_missed_the_posterior_is_flagged() {
    let (m, _, z, opt, ml) = paper_record();
    let good = fit_model(&m, &z, 0.01, &opt, ml.clone(), 24, None).unwrap();
    let truth = evidence::sampled_evidence(&good, &z, 0.01, opt.p0, evidence::DRAWS, false);
    let mut bad = fit_model(&m, &z, 0.01, &opt, ml.clone(), 24, None).unwrap();
    for (p, sd) in bad.params.iter_mut().zip(&ml.ln_sd) {
        p.ln_mean += 30.0 * sd;
    }
    bad.ln_evidence -= 50.0;
    let e = evidence::sampled_evidence(&bad, &z, 0.01, opt.p0, evidence::DRAWS, false);
    eprintln!("off-peak grid: sampled {:.3} +- {:.3} (ESS {:.0}) against {:.3} +- {:.3}", e.ln_z, e.se, e.ess, truth.ln_z, truth.se);
    assert!((e.ln_z - truth.ln_z).abs() < 4.0 * (e.se.powi(2) + truth.se.powi(2)).sqrt(), "{} vs {}", e.ln_z, truth.ln_z);
    match e.agreement(bad.ln_evidence) {
        Agreement::GridLow(d) => assert!((d - 50.0).abs() < 1.0, "{d}"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(truth.agreement(good.ln_evidence + 50.0), Agreement::GridHigh(_)));
    assert!(e.words(bad.ln_evidence).contains("nats low"), "{}", e.words(bad.ln_evidence));
}

/// A ranking grid that missed part of the posterior is caught: on 3e4 readings of quantized white
/// noise, wn+gm+osc's axis-aligned 4^6 ranking grid misses the ridge where the oscillation is
/// negligible and its ln Z comes out low; the sampled ln Z is more than 2 ln 20 above it, which an
/// unbiased estimate reaches by chance with probability below 1 / 400 (Markov) whatever its
/// effective draws.
#[test]
fn a_ranking_grid_that_missed_a_ridge_is_flagged() {
    let (dt, q) = (0.01, 0.05f64.to_radians());
    let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: None, progress: false, screen: true, whittle: false };
    let z: Vec<f64> = simulate_axis(&Model::parse("wn+gm").unwrap(), &[2.5e-5, 1e-14, 1.0], dt, 30_000, 8205, 0)
        .iter()
        .map(|v| (v / q).round() * q)
        .collect();
    let m = Model::parse("wn+gm+osc").unwrap();
    let ml = ml_fit(&m, &z, dt, opt.p0, false);
    let f = fit_model(&m, &z, dt, &opt, ml, default_points(m.dim(), RANK_BUDGET), None).unwrap();
    let e = evidence::sampled_evidence(&f, &z, dt, opt.p0, evidence::DRAWS, false);
    eprintln!("{}: grid ({}) ln Z {:.2}; sampled {}", m, f.layout, f.ln_evidence, e.words(f.ln_evidence));
    match e.agreement(f.ln_evidence) {
        Agreement::GridLow(d) => assert!(d > 2.0 * AGREE_NATS, "{d}"),
        other => panic!("{other:?}: {}", e.words(f.ln_evidence)),
    }
}

/// The grid's ln Z equals a brute-force integral of the likelihood over the prior: a fine 400 x 400
/// rectangle rule in ln theta over ML +- 12 CRB sigmas for the paper's model (beyond which the
/// likelihood is negligible), for both layouts (rotated along the principal axes, axis-aligned).
#[test]
fn evidence_equals_a_fine_integral() {
    let (m, theta, z, opt, ml) = paper_record();
    let fit = fit_model(&m, &z, 0.01, &opt, ml.clone(), 24, None).unwrap();
    // fine integral over ML +- 12 CRB sigmas
    let ranges = ml_box(&ml, 12.0);
    let (_, _, fine) = fine_integral(&m, &z, 0.01, &ranges, 400);
    assert!(fit.layout.contains("principal axes"), "{}", fit.layout);
    assert!((fit.ln_evidence - fine).abs() < 0.02, "rotated grid ln Z {} vs fine {}", fit.ln_evidence, fine);
    // the axis-aligned layout (started from a given grid) agrees too
    let start = NdGrid::log_spaced(&ranges, &[24, 24]).unwrap();
    let axis = fit_model(&m, &z, 0.01, &opt, ml.clone(), 24, Some(&start)).unwrap();
    assert!(axis.layout.contains("axis-aligned"));
    assert!((axis.ln_evidence - fine).abs() < 0.05, "axis grid ln Z {} vs fine {}", axis.ln_evidence, fine);
    // and the posterior mean of R sits within its spread of the truth
    let r = &fit.params[0];
    assert!((r.mean - theta[0]).abs() < 4.0 * r.std, "R {} +- {}", r.mean, r.std);
}

/// A lattice that reaches into the prior (wn+gm on 2e4 s, where a slower term with the same
/// Q = 2 sigma^2 dt / tau is nearly as likely, up to the tau ceiling): grown along that tail (tau
/// 1e3 s), or from the first lattice on (tau 1e4 s: the ML point 2.1 CRB sigmas from the ceiling,
/// declined before). The rotated layout is kept, the cells outside the prior dropped, tau
/// reported bounded from below only, and the evidence and the bound equal those of a fine 80^3
/// integral over the lattice's extent inside the prior (tolerances: the grown lattice's measured
/// error 0.003 nats; the first lattice's 0.11, its cells cut by the bound counted whole at a step of
/// 1.125 sigmas). A Gaussian posterior far from the bounds is not reported bounded.
#[test]
fn a_lattice_reaching_into_the_prior_reports_the_bound_and_keeps_the_evidence() {
    let m = Model::parse("wn+gm").unwrap();
    let dt = 1.0;
    let params = m.params(dt);
    let (plo, phi) = ln_prior(&params[2]);
    let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: None, progress: false, screen: true, whittle: false };
    for (tau, seed, grown, tol_z) in [(1e3, 2, true, 0.1), (1e4, 1, false, 0.2)] {
        let z = simulate_axis(&m, &[1e-4, 1e-6, tau], dt, 20_000, seed, 0);
        let ml = ml_fit(&m, &z, dt, 1e-2, false);
        let fit = fit_model(&m, &z, dt, &opt, ml.clone(), 9, None).unwrap();
        eprintln!("tau {tau}: {}: {}", fit.layout, fit.how);
        assert!(fit.grid.is_none() && fit.how.contains("runs into the prior"), "{}: {}", fit.layout, fit.how);
        assert_eq!(fit.how.contains("reach doubled"), grown, "{}", fit.how);
        // the first lattice itself reached past the prior: fewer than its 9^3 cells are inside
        assert!(grown || fit.points.len() < 729, "{}", fit.layout);
        assert!(fit.points.iter().all(|p| p[2].ln() <= phi), "a hypothesis outside the prior");
        let Identified::LowerBound(tau_lo) = fit.params[2].identified else { panic!("tau {:?}", fit.params[2].identified) };
        assert_eq!(fit.params[0].identified, Identified::Yes);
        let ranges = lattice_extent(&fit, dt);
        assert!(ranges[2].1.ln() > phi - 1e-9 && ranges[2].0.ln() > plo);
        let (g, a, fine) = fine_integral(&m, &z, dt, &ranges, 80);
        let fine_lo = quantile(&g.axes[2], &a.marginals[2], 0.05);
        eprintln!("ln Z {} vs fine {fine}; tau > {tau_lo} vs fine {fine_lo}", fit.ln_evidence);
        assert!((fit.ln_evidence - fine).abs() < tol_z, "ln Z {} vs fine {fine}", fit.ln_evidence);
        assert!((tau_lo / fine_lo).ln().abs() < 0.25, "tau's 95 % lower bound {tau_lo} vs fine {fine_lo}");
    }
    // the helper itself on a Gaussian in the middle of the prior: bounded nowhere
    let l = nalgebra::DMatrix::from_diagonal_element(1, 1, 0.1);
    let lnx: Vec<Vec<f64>> = (-20..=20).map(|i| vec![(1e2f64).ln() + 0.1 * 0.25 * i as f64]).collect();
    let w: Vec<f64> = (-20..=20).map(|i| (-0.5 * (0.25 * i as f64).powi(2)).exp()).collect();
    assert_eq!(bound_mass(&params[2..], &lnx, &w, &l, 0.25), vec![(false, false)]);
    // and flat up to the ceiling: bounded there
    let lnx: Vec<Vec<f64>> = (0..=40).map(|i| vec![phi - 0.025 * i as f64]).collect();
    assert_eq!(bound_mass(&params[2..], &lnx, &vec![1.0; 41], &l, 0.25), vec![(false, true)]);
}

/// A posterior with a long tail along one principal axis (wn+rw on 50 s, where a smaller Q trades
/// against R): the rotated lattice doubles its reach on that side only, and its evidence and
/// ln-theta moments equal a fine 400^2 integral over everything the lattice covered and more.
#[test]
fn a_grown_lattice_follows_a_tail_and_keeps_the_evidence() {
    let m = Model::paper();
    let z = simulate_axis(&m, &[1e-4, 1e-9], 0.01, 5_000, 3, 0);
    let opt = Options { backend: Backend::Cpu, p0: 1e-2, points: None, progress: false, screen: true, whittle: false };
    let ml = ml_fit(&m, &z, 0.01, 1e-2, false);
    let fit = fit_model(&m, &z, 0.01, &opt, ml.clone(), 9, None).unwrap();
    assert!(fit.layout.contains("principal axes") && !fit.layout.starts_with("9^2"), "not grown: {}", fit.layout);
    assert!(fit.how.contains("reach doubled"), "{}", fit.how);
    // the fine grid: the lattice's extent in each ln theta and two CRB sigmas beyond, inside the prior
    let (_, a, fine) = fine_integral(&m, &z, 0.01, &lattice_extent(&fit, 0.01), 400);
    assert!((fit.ln_evidence - fine).abs() < 0.02, "grown lattice ln Z {} vs fine {}", fit.ln_evidence, fine);
    for (d, p) in fit.params.iter().enumerate() {
        assert!((p.ln_mean - a.ln_mean[d]).abs() < 0.05 * a.ln_sd[d], "{}: ln mean {} vs fine {}", p.param.name, p.ln_mean, a.ln_mean[d]);
        assert!((p.ln_std / a.ln_sd[d] - 1.0).abs() < 0.05, "{}: ln sd {} vs fine {}", p.param.name, p.ln_std, a.ln_sd[d]);
    }
}

/// An axis-aligned grid too coarse for the posterior (the paper's model from +-12 CRB sigmas at 5
/// points per parameter: a step of 6 sigmas, which the narrowing rule, needing more than 13 points
/// for that, leaves) flags its parameters unresolved, in the fit, the words and
/// summary.json, with the ML point beside; the rotated lattice on the same record resolves them.
#[test]
fn a_posterior_under_three_grid_steps_is_flagged_unresolved() {
    let (m, _, z, opt, ml) = paper_record();
    let start = NdGrid::log_spaced(&ml_box(&ml, 12.0), &[5, 5]).unwrap();
    let coarse = fit_model(&m, &z, 0.01, &opt, ml.clone(), 5, Some(&start)).unwrap();
    eprintln!("{}: {:?}", coarse.how, coarse.unresolved);
    for (d, p) in coarse.params.iter().enumerate() {
        assert_eq!(p.identified, Identified::Yes);
        assert!(!p.resolved, "{} resolved on a {}-step grid: {}", p.param.name, 5, coarse.how);
        assert!(coarse.unresolved.iter().any(|u| u == &format!("{} under three grid steps", p.param.name)), "{:?}", coarse.unresolved);
        let words = param_words(p);
        assert!(words.contains("under three grid steps") && words.contains(&format!("ML {:.3e}", ml.theta[d])), "{words}");
        assert_eq!(fit_json(&coarse, 1.0, None)["params"][d]["resolved_by_grid"], json!(false));
    }
    let rotated = fit_model(&m, &z, 0.01, &opt, ml, 5, None).unwrap();
    assert!(rotated.grid.is_none() && rotated.params.iter().all(|p| p.resolved && !param_words(p).contains("grid steps")));
}

/// A grid started far too narrow is widened (x3 per run) but still cuts the posterior when the run
/// budget is spent: the parameter is reported as cut, the model as not all identified, and the
/// unresolved list names it; from a grid that holds the posterior the same model is identified.
#[test]
fn a_posterior_cut_by_the_grid_is_not_called_identified() {
    let (m, _, z, opt, ml) = paper_record();
    // +-0.1 CRB sigma of ln Q around the ML point: widened twice to +-0.9, still cut
    let (r, q) = (ml.theta[0], ml.theta[1]);
    let sq = 0.1 * ml.ln_sd[1];
    let narrow = NdGrid::log_spaced(&[(r * 0.95, r * 1.05), (q * (-sq).exp(), q * sq.exp())], &[12, 12]).unwrap();
    let cut = fit_model(&m, &z, 0.01, &opt, ml.clone(), 12, Some(&narrow)).unwrap();
    assert_eq!(cut.runs, MAX_RUNS);
    assert_eq!(cut.params[1].identified, Identified::Cut, "{}", cut.how);
    assert!(!cut.all_identified());
    assert!(cut.unresolved.iter().any(|u| u.starts_with("Q cut")), "{:?}", cut.unresolved);
    assert!(param_words(&cut.params[1]).contains("cut at the grid's edge"));
    let whole = fit_model(&m, &z, 0.01, &opt, ml, 12, None).unwrap();
    assert!(whole.all_identified() && whole.unresolved.is_empty(), "{} {:?}", whole.how, whole.unresolved);
}
