//! The noise report of one record, per axis: the overlapping Allan deviation with its intervals and the
//! IEEE 952 coefficients ([`mmae_core::stats::allan`]), the Allan deviation the identified (Q, R) posterior
//! implies beside it, and the goodness of fit of the paper's model (the MAP filter's innovations'
//! whiteness, the lag-1 autocorrelation of the differenced readings, the distance between the measured
//! and the model's Allan deviation). `mmae allan` and `mmae identify` both build it.
use crate::pipeline::identify::bank::Identification;
use mmae_core::bank::likelihood::normalised_innovations;
use mmae_core::bank::Sample;
use mmae_core::model::units;
use mmae_core::stats::allan::{self, AllanAxis, Coefficient, Coefficients};
use mmae_core::stats::whiteness::{ljung_box, LjungBox};
use serde_json::{json, Value};

/// Options of the report.
#[derive(Debug, Clone, Copy)]
pub struct ReportOptions {
    /// Averaging times per decade.
    pub per_decade: usize,
    /// Confidence of the Allan intervals and credibility of the model band (e.g. 0.95).
    pub confidence: f64,
    /// Bias prior variance of the MAP filter [(rad/s)^2].
    pub p0: f64,
}

/// Lags of the Ljung-Box test.
pub const LB_LAGS: usize = 20;
/// p-value below which the whiteness test says the data reject the model.
pub const REJECT_P: f64 = 0.01;

/// The model's Allan deviation beside the data's.
#[derive(Debug, Clone)]
pub struct ModelOverlay {
    /// Posterior mean and credible band of the model's Allan deviation [rad/s], at the data's taus.
    pub mean: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    /// The band against the data's intervals at every tau, each on its own and all together.
    pub band: allan::BandCheck,
}

/// The paper's model's goodness of fit on one axis.
#[derive(Debug, Clone)]
pub struct Fit {
    /// MAP (Q, R) the filter ran with.
    pub map_q: f64,
    pub map_r: f64,
    pub ljung_box: LjungBox,
    /// Lag-1 autocorrelation of the differenced readings, and the model's -R / (Q + 2 R).
    pub diff_lag1: f64,
    pub diff_lag1_model: f64,
}

impl Fit {
    pub fn rejected(&self) -> bool {
        self.ljung_box.p_value < REJECT_P
    }
}

/// One axis of the report.
#[derive(Debug, Clone)]
pub struct AxisReport {
    pub axis: &'static str,
    pub allan: AllanAxis,
    pub coef: Coefficients,
    pub model: Option<ModelOverlay>,
    pub fit: Option<Fit>,
    /// Samples the Allan deviation used (the longest stretch of valid samples).
    pub n_used: usize,
}

/// The longest run of consecutive valid samples (the Allan deviation needs an unbroken record).
pub fn longest_valid_run(samples: &[Sample]) -> &[Sample] {
    let (mut best, mut start) = ((0, 0), None);
    for (k, s) in samples.iter().chain(std::iter::once(&Sample::missing())).enumerate() {
        match (s.valid, start) {
            (true, None) => start = Some(k),
            (false, Some(b)) => {
                if k - b > best.1 - best.0 {
                    best = (b, k);
                }
                start = None;
            }
            _ => {}
        }
    }
    &samples[best.0..best.1]
}

/// Builds the report. `ids` holds one identification per axis (a per-axis bank's, or the pooled one
/// three times), for the model overlay and the fit; without it only the Allan part is made.
pub fn build(samples: &[Sample], dt: f64, ids: Option<[&Identification; 3]>, opt: &ReportOptions) -> Vec<AxisReport> {
    let run = longest_valid_run(samples);
    let ms = allan::averaging_factors(run.len(), opt.per_decade);
    (0..3)
        .map(|a| {
            let y: Vec<f64> = run.iter().map(|s| s.z[a]).collect();
            let al = allan::allan_axis(&y, dt, &ms, opt.confidence);
            let coef = allan::coefficients(&al);
            let (model, fit) = match ids {
                None => (None, None),
                Some(ids) => {
                    let id = ids[a];
                    let (mean, lo, hi) = allan::model_band(&id.grid.q, &id.grid.r, &id.posterior, &al.m, opt.confidence);
                    let band = allan::band_check(&al, &mean, &lo, &hi, (0.0, f64::INFINITY));
                    let (q, r) = (id.grid.q[id.moments.map_index], id.grid.r[id.moments.map_index]);
                    // a per-axis bank's samples hold the axis in z[0]; the pooled filter runs each axis
                    let e = normalised_innovations(samples, a, q, r, opt.p0);
                    let dy: Vec<f64> = y.windows(2).map(|w| w[1] - w[0]).collect();
                    let fit = Fit {
                        map_q: q,
                        map_r: r,
                        ljung_box: ljung_box(&e, LB_LAGS),
                        diff_lag1: mmae_core::stats::whiteness::acf(&dy, 1)[0],
                        diff_lag1_model: -r / (q + 2.0 * r),
                    };
                    (Some(ModelOverlay { mean, lo, hi, band }), Some(fit))
                }
            };
            AxisReport { axis: mmae_core::model::AXIS_NAMES[a], allan: al, coef, model, fit, n_used: run.len() }
        })
        .collect()
}

/// The report's Allan part from streamed cumulative sums ([`allan::CumSum`], one per axis, no gaps): the
/// record itself is never held. No model overlay or fit (those need the bank, which needs the samples).
pub fn build_streamed(sums: &[allan::CumSum; 3], dt: f64, opt: &ReportOptions) -> Vec<AxisReport> {
    let n = sums[0].c.len().saturating_sub(1);
    let ms = allan::averaging_factors(n, opt.per_decade);
    (0..3)
        .map(|a| {
            let al = allan::allan_from_cumsum(&sums[a].c, dt, &ms, opt.confidence);
            let coef = allan::coefficients(&al);
            AxisReport { axis: mmae_core::model::AXIS_NAMES[a], allan: al, coef, model: None, fit: None, n_used: n }
        })
        .collect()
}

fn coef_json(c: &Option<Coefficient>) -> Value {
    match c {
        Some(c) => json!(c.value),
        None => Value::Null,
    }
}

fn coef_detail(c: &Option<Coefficient>) -> Value {
    c.map(|c| json!({"value": c.value, "lo": c.lo, "hi": c.hi, "tau_s": c.tau_s, "slope": c.slope})).unwrap_or(Value::Null)
}

/// `{"axes": [{"tau_s", "adev", "lo", "hi", "n", "b", "k", ...}, x3], ...}`: adev, lo, hi in rad/s; N in
/// rad/sqrt(s), B in rad/s, K in rad/s/sqrt(s) (null where the record shows no such slope).
pub fn json(reports: &[AxisReport], opt: &ReportOptions) -> Value {
    let axes: Vec<Value> = reports
        .iter()
        .map(|r| {
            let mut v = json!({
                "axis": r.axis,
                "tau_s": r.allan.tau_s, "adev": r.allan.adev, "lo": r.allan.lo, "hi": r.allan.hi,
                "edf": r.allan.edf, "noise_alpha": r.allan.alpha,
                "n": coef_json(&r.coef.n), "b": coef_json(&r.coef.b), "k": coef_json(&r.coef.k),
                "coefficients": {"n_rad_sqrt_s": coef_detail(&r.coef.n), "b_rad_s": coef_detail(&r.coef.b), "b_below_rad_s": r.coef.b_below, "k_rad_s_sqrt_s": coef_detail(&r.coef.k)},
                "samples_used": r.n_used,
            });
            if let Some(m) = &r.model {
                v["model"] = json!({"adev_mean": m.mean, "adev_lo": m.lo, "adev_hi": m.hi, "tau_outside_s": m.band.outside,
                    "fits": m.band.outside.is_empty(), "tau_outside_simultaneous_s": m.band.outside_simultaneous,
                    "fits_simultaneous": m.band.outside_simultaneous.is_empty(), "simultaneous_per_tau_confidence": m.band.per_tau_simultaneous()});
            }
            if let Some(f) = &r.fit {
                v["fit"] = json!({
                    "map_q": f.map_q, "map_r": f.map_r,
                    "ljung_box": {"statistic": f.ljung_box.statistic, "lags": f.ljung_box.lags, "p_value": f.ljung_box.p_value,
                        "acf": f.ljung_box.acf, "band_95": f.ljung_box.band},
                    "diff_lag1_acf": f.diff_lag1, "diff_lag1_acf_model": f.diff_lag1_model,
                    "rejected": f.rejected(),
                });
            }
            v
        })
        .collect();
    json!({"axes": axes, "confidence": opt.confidence, "estimator": "overlapping Allan deviation (IEEE Std 952 Annex C), EDF per NIST SP 1065 Table 5 with lag-1 noise identification"})
}

/// The sentences the report adds to the warnings: where the data reject the model.
pub fn warnings(reports: &[AxisReport]) -> Vec<String> {
    let mut w = Vec::new();
    for r in reports {
        if let Some(f) = &r.fit {
            if f.rejected() {
                w.push(format!(
                    "axis {}: the MAP filter's innovations are not white (Ljung-Box, {} lags, p = {:.1e}; lag-1 autocorrelation of the differenced readings {:.3}, the model's {:.3}): the data reject the bias random walk + white noise model, and its posterior spread understates the uncertainty",
                    r.axis, f.ljung_box.lags, f.ljung_box.p_value, f.diff_lag1, f.diff_lag1_model
                ));
            }
        }
        if let Some(m) = &r.model {
            let sim = &m.band.outside_simultaneous;
            if !sim.is_empty() {
                let (a, b) = (sim.iter().copied().fold(f64::INFINITY, f64::min), sim.iter().copied().fold(0.0, f64::max));
                w.push(format!(
                    "axis {}: the model's Allan deviation misses the data's simultaneous {:.0} % intervals (all {} averaging times together) at {} of them (between {} s and {} s; outside the interval of each time on its own at {}): noise the paper's model lacks (bias instability, quantization)",
                    r.axis,
                    100.0 * m.band.confidence,
                    m.band.checked,
                    sim.len(),
                    sig3(a),
                    sig3(b),
                    m.band.outside.len()
                ));
            }
        }
    }
    w
}

/// `v` to three significant digits, without an exponent in the usual range of averaging times.
pub fn sig3(v: f64) -> String {
    if !(v.is_finite() && v > 0.0) {
        return format!("{v}");
    }
    let d = (2 - v.log10().floor() as i32).max(0) as usize;
    format!("{v:.d$}")
}

fn fmt_coef(c: &Option<Coefficient>, to_unit: f64, unit: &str, si: Option<&str>) -> String {
    match c {
        Some(c) => format!(
            "{:.3} [{:.3}, {:.3}] {unit}{} (tau {} s)",
            c.value * to_unit,
            c.lo * to_unit,
            c.hi * to_unit,
            si.map_or(String::new(), |u| format!(" = {:.3e} {u}", c.value)),
            sig3(c.tau_s)
        ),
        None => "no such slope in this record".into(),
    }
}

/// Table rows: per axis N, B, K in the units people quote (and N, K in the SI units Kalibr and OpenVINS
/// configurations take: rad/s/sqrt(Hz) = rad/sqrt(s), rad/s^2/sqrt(Hz) = rad/s/sqrt(s)), and the fit.
pub fn rows(reports: &[AxisReport]) -> Vec<(String, String)> {
    let deg_h = 180.0 / std::f64::consts::PI * 3600.0;
    let mut rows = Vec::new();
    for r in reports {
        let a = r.axis;
        // N [rad/sqrt(s)] -> deg/sqrt(h); B [rad/s] -> deg/h; K [rad/s/sqrt(s)] -> deg/h/sqrt(h)
        rows.push((format!("{a}: ARW N"), fmt_coef(&r.coef.n, units::arw_to_deg_per_sqrt_h(1.0), "deg/sqrt(h)", Some("rad/s/sqrt(Hz)"))));
        let b = match (&r.coef.b, r.coef.b_below) {
            (None, Some(hi)) => format!(
                "not found in this record: the Allan deviation still falls at its longest averaging time ({} s), so B < {:.3} deg/h",
                sig3(*r.allan.tau_s.last().unwrap_or(&0.0)),
                hi * deg_h
            ),
            (None, None) => "not found in this record (no minimum of the Allan deviation)".into(),
            _ => fmt_coef(&r.coef.b, deg_h, "deg/h", None),
        };
        rows.push((format!("{a}: bias instability B"), b));
        rows.push((
            format!("{a}: rate random walk K"),
            fmt_coef(&r.coef.k, units::rrw_to_deg_per_h_sqrt_h(1.0), "deg/h/sqrt(h)", Some("rad/s^2/sqrt(Hz)")),
        ));
        if let Some(f) = &r.fit {
            rows.push((
                format!("{a}: model fit"),
                format!(
                    "{}: Ljung-Box p = {:.2e}; diff. lag-1 acf {:.3} (model {:.3}); Allan band outside the data's CI at {} of {} taus, each on its own ({} outside the simultaneous CIs)",
                    if f.rejected() { "REJECTED" } else { "consistent" },
                    f.ljung_box.p_value,
                    f.diff_lag1,
                    f.diff_lag1_model,
                    r.model.as_ref().map_or(0, |m| m.band.outside.len()),
                    r.allan.tau_s.len(),
                    r.model.as_ref().map_or(0, |m| m.band.outside_simultaneous.len())
                ),
            ));
        }
    }
    rows
}

/// allan.png: the three axes' Allan deviations with their intervals, and the model's band beside each.
/// Where an axis' coefficients sit on its curve [deg/h]: N on the -1/2 line at the tau it was read at
/// (N / sqrt(tau)), K on the +1/2 line (K sqrt(tau / 3)), B at the flat minimum (sqrt(2 ln 2 / pi) B), each
/// labelled with its axis (IEEE Std 952, Annex C).
fn marks(r: &AxisReport, deg_h: f64) -> Vec<(f64, f64, String)> {
    let c = &r.coef;
    let b_at = (2.0 * std::f64::consts::LN_2 / std::f64::consts::PI).sqrt();
    [
        c.n.map(|n| (n.tau_s, n.value / n.tau_s.sqrt(), "N")),
        c.b.map(|b| (b.tau_s, b.value * b_at, "B")),
        c.k.map(|k| (k.tau_s, k.value * (k.tau_s / 3.0).sqrt(), "K")),
    ]
    .into_iter()
    .flatten()
    .map(|(t, v, l)| (t, v * deg_h, format!("  {l} {}", r.axis)))
    .collect()
}

pub fn figure(out: &crate::io::out::OutDir, reports: &[AxisReport], title: &str) -> crate::Result<String> {
    let deg_h = 180.0 / std::f64::consts::PI * 3600.0;
    let colors = [crate::plot::FIXED, crate::plot::ORACLE, crate::plot::MMAE];
    let panels: Vec<crate::plot::AllanCurve> = reports
        .iter()
        .zip(colors)
        .map(|(r, color)| crate::plot::AllanCurve {
            name: format!("{} (data, 95% CI)", r.axis),
            tau: r.allan.tau_s.clone(),
            adev: r.allan.adev.iter().map(|v| v * deg_h).collect(),
            lo: r.allan.lo.iter().map(|v| v * deg_h).collect(),
            hi: r.allan.hi.iter().map(|v| v * deg_h).collect(),
            models: r
                .model
                .iter()
                .map(|m| crate::plot::ModelBand {
                    name: format!("{} model (MMAE posterior)", r.axis),
                    mean: m.mean.iter().map(|v| v * deg_h).collect(),
                    lo: m.lo.iter().map(|v| v * deg_h).collect(),
                    hi: m.hi.iter().map(|v| v * deg_h).collect(),
                    color: None,
                    wide: false,
                })
                .collect(),
            color,
            marks: marks(r, deg_h),
        })
        .collect();
    crate::pipeline::report::figure(out, "allan.png", |p| crate::plot::allan(p, title, &panels))
}
