//! Composite gyro noise models: per axis, the reading is a constant turn-on bias plus a sum of
//! independent components,
//!
//! | name | component | parameters | per-sample process |
//! |---|---|---|---|
//! | `wn` | white rate noise (the paper's eta2) | R [(rad/s)^2] | v\[k\] ~ N(0, R) |
//! | `rw` | bias random walk (the paper's eta1) | Q [(rad/s)^2 per step] | b[k+1] = b\[k\] + N(0, Q) |
//! | `gm` | first-order Gauss-Markov (AR(1)) bias | sigma^2 [(rad/s)^2] (stationary variance), tau \[s\] | g[k+1] = phi g\[k\] + N(0, sigma^2 (1 - phi^2)), phi = exp(-dt / tau) |
//! | `osc` | damped oscillation: a narrow-band line (a structural resonance, a drive frequency), the first state of a 2-D isotropic AR(1) rotated by omega = 2 pi f dt per sample | sigma^2 [(rad/s)^2], f \[Hz\] (prior up to the Nyquist frequency), tau \[s\] | s[k+1] = rho R(omega) s\[k\] + N(0, sigma^2 (1 - rho^2) I), rho = exp(-dt / tau); autocovariance sigma^2 rho^l cos(omega l) |
//! | `ma` | two-sample moving-average noise: white noise summed over adjacent samples (a sensor's output filter: decimation by averaging, a Bartlett window) | Ma [(rad/s)^2] | u\[k\] + u[k-1], u ~ N(0, Ma) |
//! | `qn` | quantization noise: white noise on the differenced reading (IEEE 952 angle quantization) | Qn [(rad/s)^2] | u\[k\] - u[k-1], u ~ N(0, Qn) |
//!
//! `wn+ma` is the first-order moving average MA(1) e\[k\] + theta e[k-1] with 0 <= theta <= 1 (R =
//! s^2 (1 - theta)^2, Ma = s^2 theta), as `wn+qn` is with -1 <= theta <= 0. It is the reading noise of a
//! sensor whose output averages its internal samples: its spectrum falls towards the Nyquist frequency
//! as (1 + theta^2 + 2 theta cos w), a shape a fast Gauss-Markov term (falling as 1 / |1 - phi e^{-iw}|^2)
//! matches only in its lag-1 correlation (ADIS16405 x and y: theta 0.17; the ML of wn+gm+ma is 397 and
//! 435 nats above wn+gm+gm's, with one parameter fewer).
//!
//! `osc` is the one component whose transition is not diagonal: its two states are always the filter's
//! first two, with F = rho [[cos w, sin w], [-sin w, cos w]] there ([`StateSpace::rot`] the off-diagonal
//! rho sin w). Its reading is an ARMA(2,1) with poles rho e^{+-i w}: a spectral peak at f of width
//! 1 / (pi tau), which no sum of first-order terms can make (ADIS16405 z: a line near 20 Hz).
//!
//! `wn+rw` is the paper's model. Every model has `wn` (the measurement noise that keeps the innovation
//! variance positive) and at most [`MAX_STATES`] filter states (`rw`, each `gm`, `ma` and `qn` hold one
//! each, `osc` two; the constant bias is not a state: [`crate::bank::composite`] integrates it out
//! exactly).
//!
//! Each parameter has a log-uniform prior over a fixed range ([`Param::prior`]): the evidence of a model
//! (its marginal likelihood) is only comparable across models, and across records, under priors that do
//! not depend on the data. The ranges span what MEMS gyros show (datasheets and IEEE 952's examples: white
//! noise 0.001-1 deg/s/sqrt(Hz) at 1-1000 Hz, rate random walk to 1e4 deg/h/sqrt(h), bias instability
//! 0.1-1000 deg/h with correlation times from the sensor's own filters (ms) to hours); they are wide, so
//! each extra component pays an honest Occam factor.
use std::fmt;

/// One noise component ([module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Component {
    /// White rate noise (the paper's R).
    Wn,
    /// Bias random walk (the paper's Q).
    Rw,
    /// A first-order Gauss-Markov term (variance, correlation time).
    Gm,
    /// A damped oscillation (variance, correlation time, frequency).
    Osc,
    /// A first-order moving-average term.
    Ma,
    /// Quantization noise (white in angle).
    Qn,
}

impl Component {
    /// The name in model strings (`wn`, `rw`, `gm`, `osc`, `ma`, `qn`).
    pub fn name(self) -> &'static str {
        match self {
            Component::Wn => "wn",
            Component::Rw => "rw",
            Component::Gm => "gm",
            Component::Osc => "osc",
            Component::Ma => "ma",
            Component::Qn => "qn",
        }
    }
    /// Filter states the component adds.
    fn states(self) -> usize {
        match self {
            Component::Wn => 0,
            Component::Osc => 2,
            _ => 1,
        }
    }
    /// Parameters the component has (their order: [`Model::params`]).
    pub fn n_params(self) -> usize {
        match self {
            Component::Gm => 2,
            Component::Osc => 3,
            _ => 1,
        }
    }
}

/// What a parameter is, for tables, summary.json and the prior.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// `R`, `Q`, `gm1_var`, `gm1_tau`, `gm2_var`, `gm2_tau`, `ma_var`, `qn_var`.
    pub name: String,
    /// Its unit as tables print it.
    pub unit: &'static str,
    /// The log-uniform prior's range (lo, hi) in `unit`.
    pub prior: (f64, f64),
}

/// Log-uniform prior ranges ([module docs](self)).
pub const PRIOR_R: (f64, f64) = (1e-12, 1.0);
/// The random walk's Q [(rad/s)^2 per step].
pub const PRIOR_Q: (f64, f64) = (1e-24, 1e-6);
/// A Gauss-Markov term's stationary variance [(rad/s)^2].
pub const PRIOR_GM_VAR: (f64, f64) = (1e-14, 1e-4);
/// A Gauss-Markov term's correlation time \[s\].
pub const PRIOR_GM_TAU: (f64, f64) = (1e-3, 1e5);
/// Quantization noise's variance [(rad/s)^2].
pub const PRIOR_QN: (f64, f64) = (1e-14, 1e-2);
/// The moving-average term's variance: the same range as white noise's lower part and quantization's.
pub const PRIOR_MA: (f64, f64) = (1e-14, 1e-2);
/// The oscillation's frequency \[Hz\]: from a period of 1000 s to the Nyquist frequency 1 / (2 dt), the
/// upper end set by the sampling (a line above it is read as its alias below it, and a prior past it
/// would count each alias' likelihood again). Its variance and tau have the Gauss-Markov term's ranges.
pub const PRIOR_OSC_FREQ_LO: f64 = 1e-3;

/// A composite model: `wn` first, then the other components in the order written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Model {
    /// Its components, `wn` first.
    pub components: Vec<Component>,
}

/// The catalogue `--model auto` ranks: the paper's model, one and two Gauss-Markov terms with and
/// without the random walk, quantization noise, the moving-average reading noise with one or two
/// Gauss-Markov terms (with and without the walk), and an oscillation beside a Gauss-Markov term, with
/// and without the moving average, or beside the walk and the moving average (four states at most).
/// Decision: no five-state member (wn+rw+gm+osc+ma) although every engine runs one: it
/// nests every osc member, so `select` never skips it, and its 5^8 ranking lattice would add about 630 s
/// per axis of 1e6 readings on 2 cores to every `auto` run (BENCHMARKS.md). `--model`
/// runs it.
pub const CATALOGUE: [&str; 12] = [
    "wn+rw",
    "wn+gm",
    "wn+rw+gm",
    "wn+gm+gm",
    "wn+rw+gm+gm",
    "wn+rw+qn",
    "wn+gm+ma",
    "wn+rw+gm+ma",
    "wn+gm+gm+ma",
    "wn+gm+osc",
    "wn+gm+osc+ma",
    "wn+rw+osc+ma",
];

/// The [`CATALOGUE`]'s members, parsed (in its order).
pub fn catalogue() -> Vec<Model> {
    CATALOGUE.iter().map(|m| Model::parse(m).expect("a catalogue member parses")).collect()
}

impl Model {
    /// Parses `wn+rw+gm`-style names: components joined by `+`, `wn` exactly once, `rw`, `osc`, `ma` and
    /// `qn` at most once, at least one and at most [`MAX_STATES`] states.
    pub fn parse(s: &str) -> Result<Model, String> {
        let mut c = Vec::new();
        for t in s.split('+') {
            c.push(match t.trim() {
                "wn" => Component::Wn,
                "rw" => Component::Rw,
                "gm" => Component::Gm,
                "osc" => Component::Osc,
                "ma" => Component::Ma,
                "qn" => Component::Qn,
                other => {
                    return Err(format!(
                        "unknown noise component '{other}' in model '{s}' (components: wn, rw, gm, osc, ma, qn, joined by '+')"
                    ))
                }
            });
        }
        let count = |k: Component| c.iter().filter(|&&x| x == k).count();
        if count(Component::Wn) != 1 {
            return Err(format!("model '{s}' must contain white noise 'wn' exactly once"));
        }
        if [Component::Rw, Component::Osc, Component::Ma, Component::Qn].iter().any(|&k| count(k) > 1) {
            return Err(format!("model '{s}': 'rw', 'osc', 'ma' and 'qn' may appear at most once"));
        }
        let states: usize = c.iter().map(|x| x.states()).sum();
        if states == 0 {
            // white noise alone has no state for the filter to carry (and a constant bias beside it is
            // what every model integrates out): the smallest model is the paper's
            return Err(format!(
                "model '{s}' has no component beside the white noise: add rw, gm, osc, ma or qn (the paper's model is wn+rw)"
            ));
        }
        if states > MAX_STATES {
            return Err(format!("model '{s}' needs {states} filter states; at most {MAX_STATES} are supported"));
        }
        // canonical order: wn, rw, gm..., osc, ma, qn
        c.sort_by_key(|x| match x {
            Component::Wn => 0,
            Component::Rw => 1,
            Component::Gm => 2,
            Component::Osc => 3,
            Component::Ma => 4,
            Component::Qn => 5,
        });
        Ok(Model { components: c })
    }

    /// The paper's model.
    pub fn paper() -> Model {
        Model::parse("wn+rw").expect("catalogue model")
    }

    /// The model's string, components joined by `+` (`wn+rw+gm`).
    pub fn name(&self) -> String {
        self.components.iter().map(|c| c.name()).collect::<Vec<_>>().join("+")
    }

    /// The parameters in order (the order of every parameter vector `theta`), with their priors at
    /// sample interval `dt` \[s\] (only the oscillation's frequency range depends on it).
    pub fn params(&self, dt: f64) -> Vec<Param> {
        let mut out = Vec::new();
        let mut gm = 0;
        for c in &self.components {
            match c {
                Component::Wn => out.push(Param { name: "R".into(), unit: "(rad/s)^2", prior: PRIOR_R }),
                Component::Rw => out.push(Param { name: "Q".into(), unit: "(rad/s)^2/step", prior: PRIOR_Q }),
                Component::Gm => {
                    gm += 1;
                    out.push(Param { name: format!("gm{gm}_var"), unit: "(rad/s)^2", prior: PRIOR_GM_VAR });
                    out.push(Param { name: format!("gm{gm}_tau"), unit: "s", prior: PRIOR_GM_TAU });
                }
                Component::Osc => {
                    out.push(Param { name: "osc_var".into(), unit: "(rad/s)^2", prior: PRIOR_GM_VAR });
                    out.push(Param { name: "osc_freq".into(), unit: "Hz", prior: (PRIOR_OSC_FREQ_LO, 0.5 / dt) });
                    out.push(Param { name: "osc_tau".into(), unit: "s", prior: PRIOR_GM_TAU });
                }
                Component::Ma => out.push(Param { name: "ma_var".into(), unit: "(rad/s)^2", prior: PRIOR_MA }),
                Component::Qn => out.push(Param { name: "qn_var".into(), unit: "(rad/s)^2", prior: PRIOR_QN }),
            }
        }
        out
    }

    /// Parameters of the model.
    pub fn dim(&self) -> usize {
        self.components.iter().map(|c| c.n_params()).sum()
    }

    /// Each component with its parameters' slice of `theta`.
    pub fn split<'a>(&'a self, theta: &'a [f64]) -> impl Iterator<Item = (Component, &'a [f64])> + 'a {
        let mut i = 0;
        self.components.iter().map(move |&c| {
            let k = c.n_params();
            i += k;
            (c, &theta[i - k..i])
        })
    }

    /// Filter states (excluding the constant bias).
    pub fn states(&self) -> usize {
        self.components.iter().map(|c| c.states()).sum()
    }

    /// The state-space form of parameters `theta` (natural units, [`Model::params`] order) at sample
    /// interval `dt` \[s\]. An oscillation's two states come first ([`StateSpace::rot`]).
    pub fn state_space(&self, theta: &[f64], dt: f64) -> StateSpace {
        let z = [0.0; MAX_STATES];
        let mut ss = StateSpace { n: 0, h: z, f: z, rot: 0.0, w: z, m: z, p0: z, rm: 0.0 };
        let push = |ss: &mut StateSpace, h: f64, f: f64, w: f64, m: f64, p0: f64| {
            let k = ss.n;
            ss.h[k] = h;
            ss.f[k] = f;
            ss.w[k] = w;
            ss.m[k] = m;
            ss.p0[k] = p0;
            ss.n += 1;
        };
        for (_, t) in self.split(theta).filter(|(c, _)| *c == Component::Osc) {
            let (var, freq, tau) = (t[0], t[1], t[2]);
            let rho = (-dt / tau).exp();
            let w = 2.0 * std::f64::consts::PI * freq * dt;
            // isotropic: the rotation keeps sigma^2 I, so W = sigma^2 (1 - rho^2) I (no cancellation)
            let q = var * -(-2.0 * dt / tau).exp_m1();
            push(&mut ss, 1.0, rho * w.cos(), q, 0.0, var);
            push(&mut ss, 0.0, rho * w.cos(), q, 0.0, var);
            ss.rot = rho * w.sin();
        }
        for (c, t) in self.split(theta) {
            match c {
                Component::Wn => ss.rm += t[0],
                // the walk starts at 0 at the first sample: the constant bias carries the start
                Component::Rw => push(&mut ss, 1.0, 1.0, t[0], 0.0, 0.0),
                Component::Gm => {
                    let (var, tau) = (t[0], t[1]);
                    let phi = (-dt / tau).exp();
                    // sigma^2 (1 - phi^2) without cancellation for tau >> dt
                    push(&mut ss, 1.0, phi, var * -(-2.0 * dt / tau).exp_m1(), 0.0, var);
                }
                Component::Osc => {} // above
                Component::Ma | Component::Qn => {
                    // state u[k-1], read with sign h (ma +, qn -); u[k] enters this reading (+) and is
                    // the next state: process noise and measurement noise share it (cross-covariance m)
                    let v = t[0];
                    let h = if c == Component::Ma { 1.0 } else { -1.0 };
                    push(&mut ss, h, 0.0, v, v, v);
                    ss.rm += v;
                }
            }
        }
        ss
    }

    /// Autocovariance of the reading at lag `l` samples, without the constant bias and the random walk
    /// (which is not stationary): the stationary components only, from their definitions (not from the
    /// state space, so the tests that compare the two check [`Model::state_space`]).
    pub fn stationary_autocov(&self, theta: &[f64], dt: f64, l: usize) -> f64 {
        let lf = l as f64;
        self.split(theta)
            .map(|(c, t)| match c {
                Component::Wn => {
                    if l == 0 {
                        t[0]
                    } else {
                        0.0
                    }
                }
                Component::Rw => 0.0,
                Component::Gm => t[0] * (-lf * dt / t[1]).exp(),
                Component::Osc => t[0] * (-lf * dt / t[2]).exp() * (2.0 * std::f64::consts::PI * t[1] * dt * lf).cos(),
                // u[k] + u[k-1] and u[k] - u[k-1]: 2 v at lag 0, +v (ma) or -v (qn) at lag 1
                Component::Ma | Component::Qn => {
                    let sign = if c == Component::Ma { 1.0 } else { -1.0 };
                    match l {
                        0 => 2.0 * t[0],
                        1 => sign * t[0],
                        _ => 0.0,
                    }
                }
            })
            .sum()
    }

    /// Spectral density of the differenced reading d\[k\] = z\[k\] - z[k-1] at angular frequency `omega`
    /// [rad/sample], normalised so that Cov(d\[k\], d[k+l]) = (1/2 pi) int_{-pi}^{pi} S(w) e^{i l w} dw
    /// [(rad/s)^2]. Differencing removes the constant bias and makes the random walk white, so every
    /// catalogue model is stationary there: S = Q + |1 - e^{-iw}|^2 (R + sum_gm sigma^2 (1 - phi^2) /
    /// |1 - phi e^{-iw}|^2 + Ma |1 + e^{-iw}|^2 + Qn |1 - e^{-iw}|^2 + S_osc), S_osc = sigma^2 (1 - rho^2)
    /// / 2 (1 / |1 - rho e^{-i(w - w0)}|^2 + 1 / |1 - rho e^{-i(w + w0)}|^2).
    pub fn differenced_spectrum(&self, theta: &[f64], dt: f64, omega: f64) -> f64 {
        let (white, d2, flat) = self.differenced_spectrum_parts(theta, dt, omega);
        white + d2 * flat
    }

    /// Spectral density of the reading itself at `omega` [rad/sample] for a model without a random walk
    /// (the stationary components' sum, normalised as [`Model::differenced_spectrum`], which is
    /// |1 - e^{-iw}|^2 times it); with a walk, where the reading is not stationary, NaN.
    pub fn stationary_spectrum(&self, theta: &[f64], dt: f64, omega: f64) -> f64 {
        if self.components.contains(&Component::Rw) {
            return f64::NAN;
        }
        self.differenced_spectrum_parts(theta, dt, omega).2
    }

    /// ln of [`Model::differenced_spectrum`]; at w = 0 without a random walk (where S = 0) the limit of
    /// ln(S / |1 - e^{-iw}|^2) instead, which has the same derivatives in theta (the divisor does not
    /// depend on theta), the only use of this value.
    fn ln_differenced_spectrum(&self, theta: &[f64], dt: f64, omega: f64) -> f64 {
        let (white, d2, flat) = self.differenced_spectrum_parts(theta, dt, omega);
        if white == 0.0 && d2 == 0.0 {
            flat.ln()
        } else {
            (white + d2 * flat).ln()
        }
    }

    /// The spectrum's parts: (the random walk's white Q, |1 - e^{-iw}|^2, the stationary components'
    /// spectrum before differencing).
    fn differenced_spectrum_parts(&self, theta: &[f64], dt: f64, omega: f64) -> (f64, f64, f64) {
        // |1 - e^{-iw}|^2 = 4 sin^2(w/2) and |1 - phi e^{-iw}|^2 = (1 - phi)^2 + phi 4 sin^2(w/2), both
        // without cancellation near w = 0 and phi = 1
        let d2 = 4.0 * (0.5 * omega).sin().powi(2);
        let (mut flat, mut white) = (0.0, 0.0);
        // |1 - rho e^{-ix}|^2 = (1 - rho)^2 + rho 4 sin^2(x/2), with 1 - rho = -expm1(-dt / tau)
        let ar1 = |tau: f64, x: f64| {
            let one_minus = -(-dt / tau).exp_m1();
            one_minus * one_minus + (1.0 - one_minus) * 4.0 * (0.5 * x).sin().powi(2)
        };
        for (c, t) in self.split(theta) {
            match c {
                Component::Wn => flat += t[0],
                Component::Rw => white += t[0],
                Component::Gm => flat += t[0] * -(-2.0 * dt / t[1]).exp_m1() / ar1(t[1], omega),
                Component::Osc => {
                    // the first coordinate of a circular complex AR(1) with pole rho e^{-i w0}: half the
                    // sum of the complex process' spectra at +-w0
                    let (var, freq, tau) = (t[0], t[1], t[2]);
                    let w0 = 2.0 * std::f64::consts::PI * freq * dt;
                    flat += 0.5 * var * -(-2.0 * dt / tau).exp_m1() * (1.0 / ar1(tau, omega - w0) + 1.0 / ar1(tau, omega + w0));
                }
                // |1 + e^{-iw}|^2 = 4 cos^2(w/2) = 4 - |1 - e^{-iw}|^2
                Component::Ma => flat += t[0] * (4.0 - d2),
                Component::Qn => flat += t[0] * d2,
            }
        }
        (white, d2, flat)
    }

    /// Expected (Fisher) information about ln theta in `n` readings, by Whittle's approximation on the
    /// differenced readings (Whittle 1953; Brockwell and Davis, *Time Series: Theory and Methods*, 2nd
    /// ed., sec. 10.8): I_ab = 1/2 sum_j d(ln S)/d(ln theta_a) d(ln S)/d(ln theta_b) over the Fourier
    /// frequencies w_j = 2 pi j / (n - 1) of the n - 1 differences. It differs from the exact
    /// information by O(1) edge terms against O(n); its inverse is the Cramer-Rao bound the bank's
    /// posterior spread is compared with (the derivatives by central differences of step 1e-5 in
    /// ln theta, relative error ~1e-10).
    pub fn whittle_information(&self, theta: &[f64], dt: f64, n: usize) -> nalgebra::DMatrix<f64> {
        let dim = theta.len();
        let m = n.saturating_sub(1).max(1);
        let h = 1e-5_f64;
        let shifted: Vec<(Vec<f64>, Vec<f64>)> = (0..dim)
            .map(|a| {
                let (mut up, mut dn) = (theta.to_vec(), theta.to_vec());
                up[a] *= h.exp();
                dn[a] *= (-h).exp();
                (up, dn)
            })
            .collect();
        let mut info = nalgebra::DMatrix::<f64>::zeros(dim, dim);
        let mut g = vec![0.0; dim];
        for j in 0..m {
            let w = 2.0 * std::f64::consts::PI * j as f64 / m as f64;
            for (a, (up, dn)) in shifted.iter().enumerate() {
                g[a] = (self.ln_differenced_spectrum(up, dt, w) - self.ln_differenced_spectrum(dn, dt, w)) / (2.0 * h);
            }
            for a in 0..dim {
                for b in 0..=a {
                    info[(a, b)] += 0.5 * g[a] * g[b];
                }
            }
        }
        for a in 0..dim {
            for b in 0..a {
                info[(b, a)] = info[(a, b)];
            }
        }
        info
    }

    /// Cramer-Rao standard deviations of ln theta from [`Model::whittle_information`], or `None` where
    /// the information is not positive definite (a component the record cannot see).
    pub fn whittle_crb_ln_sd(&self, theta: &[f64], dt: f64, n: usize) -> Option<Vec<f64>> {
        let inv = self.whittle_information(theta, dt, n).cholesky()?.inverse();
        Some((0..theta.len()).map(|a| inv[(a, a)].sqrt()).collect())
    }
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

/// At most this many filter states per hypothesis.
/// Decision: four, up from three, so that an oscillation (two states) fits beside a
/// Gauss-Markov term and the moving average (ADIS16405 z). Then five, so that an oscillation and
/// the moving average leave room for a random walk *and* a Gauss-Markov term (wn+rw+gm+osc+ma). Every
/// engine is written for up to five (the GPU kernel holds the fifth as a scalar beside its vec4 rows).
/// The `auto` catalogue has no five-state member ([`CATALOGUE`] says why); `--model` runs one.
pub const MAX_STATES: usize = 5;

/// A model's linear-Gaussian state space for one hypothesis, per sample: states s (n <= [`MAX_STATES`]),
/// z\[k\] = b + sum_j h_j s_j\[k\] + v\[k\], v ~ N(0, rm); s[k+1] = F s\[k\] + u\[k\], u_j ~ N(0, w_j)
/// independent, Cov(u_j\[k\], v\[k\]) = m_j; s_j\[0\] ~ N(0, p0_j) independent; b ~ N(0, p0_bias) the turn-on
/// bias. F is diagonal (f) except for `rot`: F\[0\]\[1\] = rot, F\[1\]\[0\] = -rot (an oscillation's two states,
/// always the first two; 0 without one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateSpace {
    /// States in use (the arrays past `n` are zero).
    pub n: usize,
    /// Observation weights h_j.
    pub h: [f64; MAX_STATES],
    /// The diagonal of F.
    pub f: [f64; MAX_STATES],
    /// The rotation entry of F's first 2 x 2 block (an oscillation), 0 without one.
    pub rot: f64,
    /// Process-noise variances w_j.
    pub w: [f64; MAX_STATES],
    /// Cross-covariances Cov(u_j, v) m_j.
    pub m: [f64; MAX_STATES],
    /// Initial state variances p0_j.
    pub p0: [f64; MAX_STATES],
    /// The measurement noise variance rm [(rad/s)^2].
    pub rm: f64,
}

impl StateSpace {
    /// F v.
    #[inline(always)]
    pub fn apply_f(&self, v: &[f64; MAX_STATES]) -> [f64; MAX_STATES] {
        let mut out: [f64; MAX_STATES] = std::array::from_fn(|j| self.f[j] * v[j]);
        out[0] += self.rot * v[1];
        out[1] -= self.rot * v[0];
        out
    }
}

/// Simulates `n` readings of one axis (without the turn-on bias) under `model` with parameters `theta`
/// at interval `dt` \[s\]; seeded (ChaCha8, `seed`, `stream`).
pub fn simulate_axis(model: &Model, theta: &[f64], dt: f64, n: usize, seed: u64, stream: u64) -> Vec<f64> {
    use rand_distr::{Distribution, StandardNormal};
    let ss = model.state_space(theta, dt);
    let mut g = super::simulate::rng(seed, stream);
    let mut nrm = || -> f64 { StandardNormal.sample(&mut g) };
    let mut s: [f64; MAX_STATES] = std::array::from_fn(|j| if j < ss.n { ss.p0[j].sqrt() * nrm() } else { 0.0 });
    let wn = theta[0];
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        // the qn state's next value is also its term in this reading
        let u: [f64; MAX_STATES] = std::array::from_fn(|j| if j < ss.n { ss.w[j].sqrt() * nrm() } else { 0.0 });
        let mut z = wn.sqrt() * nrm();
        for j in 0..ss.n {
            z += ss.h[j] * s[j];
            if ss.m[j] != 0.0 {
                z += u[j];
            }
        }
        out.push(z);
        s = ss.apply_f(&s);
        for j in 0..ss.n {
            s[j] += u[j];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_names_and_limits() {
        assert_eq!(Model::parse("rw+wn").unwrap().name(), "wn+rw");
        assert_eq!(Model::parse("wn+gm+rw+gm").unwrap().name(), "wn+rw+gm+gm");
        assert_eq!(Model::parse("wn+rw+gm").unwrap().dim(), 4);
        assert!(Model::parse("rw").unwrap_err().contains("wn"));
        // white noise alone: refused, not a filter with no state (it once panicked)
        assert!(Model::parse("wn").unwrap_err().contains("no component beside the white noise"));
        assert!(Model::parse("wn+xx").unwrap_err().contains("'xx'"));
        assert!(Model::parse("wn+rw+gm+gm+gm+gm+qn").unwrap_err().contains("states"));
        assert_eq!(Model::parse("wn+rw+gm+osc+ma").unwrap().states(), 5);
        assert!(Model::parse("wn+osc+osc").unwrap_err().contains("at most once"));
        assert_eq!(Model::parse("osc+gm+wn").unwrap().name(), "wn+gm+osc");
        assert_eq!(Model::parse("wn+osc").unwrap().states(), 2);
        for m in CATALOGUE {
            assert_eq!(Model::parse(m).unwrap().name(), m);
        }
    }

    /// The simulator's sample autocovariance matches the model's at lags 0, 1, 5, 9 (Monte Carlo, 4e5
    /// samples: the standard error of an autocovariance estimate is about var / sqrt(n) = 0.0016 var;
    /// tolerance 0.01 var, over 6 standard errors).
    #[test]
    fn simulator_matches_autocovariance() {
        for (name, theta) in
            [("wn+gm+qn", vec![1.0, 0.5, 0.05, 0.3]), ("wn+gm+ma", vec![1.0, 0.5, 0.05, 0.3]), ("wn+osc+ma", vec![1.0, 0.8, 7.0, 0.3, 0.3])]
        {
            let m = Model::parse(name).unwrap();
            let z = simulate_axis(&m, &theta, 0.01, 400_000, 3, 0);
            let n = z.len();
            let mean = z.iter().sum::<f64>() / n as f64;
            let var0 = m.stationary_autocov(&theta, 0.01, 0);
            for l in [0usize, 1, 5, 9] {
                let c: f64 = (0..n - l).map(|k| (z[k] - mean) * (z[k + l] - mean)).sum::<f64>() / (n - l) as f64;
                let want = m.stationary_autocov(&theta, 0.01, l);
                assert!((c - want).abs() < 0.01 * var0, "{name} lag {l}: {c} vs {want}");
            }
        }
    }

    /// Autocovariance of the differenced reading from [`Model::stationary_autocov`] (which the test above
    /// ties to the simulator): 2 g(l) - g(l - 1) - g(l + 1), plus the random walk's Q at lag 0.
    fn differenced_autocov(m: &Model, theta: &[f64], dt: f64, q: f64, l: usize) -> f64 {
        let g = |k: usize| m.stationary_autocov(theta, dt, k);
        2.0 * g(l) - g(l.abs_diff(1)) - g(l + 1) + if l == 0 { q } else { 0.0 }
    }

    /// The spectrum's inverse Fourier transform is the differenced reading's autocovariance (lags 0, 1,
    /// 2, 7; a 2e5-point midpoint rule on a smooth periodic integrand, exact to ~1e-12 relative).
    #[test]
    fn differenced_spectrum_matches_autocovariance() {
        let dt = 0.01;
        let k = 200_000;
        for (name, theta) in [
            ("wn+rw+gm+qn", vec![1.0, 1e-3, 0.5, 0.04, 0.3]),
            ("wn+rw+gm+ma", vec![1.0, 1e-3, 0.5, 0.04, 0.3]),
            ("wn+rw+osc+ma", vec![1.0, 1e-3, 0.5, 7.0, 0.05, 0.3]),
        ] {
            let m = Model::parse(name).unwrap();
            for l in [0usize, 1, 2, 7] {
                let s: f64 = (0..k)
                    .map(|j| {
                        let w = -std::f64::consts::PI + 2.0 * std::f64::consts::PI * (j as f64 + 0.5) / k as f64;
                        m.differenced_spectrum(&theta, dt, w) * (l as f64 * w).cos()
                    })
                    .sum::<f64>()
                    / k as f64;
                let want = differenced_autocov(&m, &theta, dt, theta[1], l);
                assert!((s - want).abs() < 1e-9 * differenced_autocov(&m, &theta, dt, theta[1], 0), "{name} lag {l}: {s} vs {want}");
            }
        }
    }

    /// Whittle's information against the exact information of N = 800 Gaussian differences,
    /// I_ab = 1/2 tr(S^-1 dS/da S^-1 dS/db) with S the Toeplitz covariance (an independent route: the
    /// autocovariance, not the spectrum). The two differ by O(1) edge terms against O(N), largest for
    /// the parameter whose information sits in the fewest low-frequency bins (the random walk's Q):
    /// with a Gauss-Markov tau of 8 samples and sqrt(R/Q) = 7 samples, at N = 800 the CRBs agree to
    /// 5.5 % on Q and 2 % on the others (measured); asserted within 8 % on each.
    #[test]
    fn whittle_information_matches_the_exact_one() {
        use nalgebra::DMatrix;
        let m = Model::parse("wn+rw+gm").unwrap();
        let theta = [1.0, 0.02, 2.0, 8.0];
        let (dt, n) = (1.0, 800);
        let toeplitz = |th: &[f64]| DMatrix::from_fn(n, n, |i, j| differenced_autocov(&m, th, dt, th[1], i.abs_diff(j)));
        let s = toeplitz(&theta);
        let lu = s.clone().lu();
        let h = 1e-5_f64;
        let a: Vec<DMatrix<f64>> = (0..4)
            .map(|d| {
                let (mut up, mut dn) = (theta.to_vec(), theta.to_vec());
                up[d] *= h.exp();
                dn[d] *= (-h).exp();
                lu.solve(&((toeplitz(&up) - toeplitz(&dn)) / (2.0 * h))).unwrap()
            })
            .collect();
        let exact = DMatrix::from_fn(4, 4, |i, j| 0.5 * a[i].component_mul(&a[j].transpose()).sum());
        let crb = |info: DMatrix<f64>| {
            let inv = info.cholesky().unwrap().inverse();
            (0..4).map(|d| inv[(d, d)].sqrt()).collect::<Vec<_>>()
        };
        let want = crb(exact);
        let got = m.whittle_crb_ln_sd(&theta, dt, n + 1).unwrap();
        for d in 0..4 {
            eprintln!("ln theta {d}: Whittle CRB {:.4}, exact {:.4}", got[d], want[d]);
            assert!((got[d] / want[d] - 1.0).abs() < 0.08, "parameter {d}: Whittle {} vs exact {}", got[d], want[d]);
        }
        // models without a random walk, whose differenced spectrum vanishes at zero frequency
        for name in ["wn+gm", "wn+gm+gm"] {
            let m = Model::parse(name).unwrap();
            let theta: Vec<f64> = if m.dim() == 3 { vec![1.0, 2.0, 8.0] } else { vec![1.0, 2.0, 8.0, 0.5, 0.5] };
            let sd = m.whittle_crb_ln_sd(&theta, dt, 100_000).unwrap();
            assert!(sd.iter().all(|v| v.is_finite() && *v > 0.0), "{name}: {sd:?}");
        }
    }
}
