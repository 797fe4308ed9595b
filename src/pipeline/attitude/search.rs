//! The attitude bank's search over (gyro offset, star sigma, Q, R), coarse to fine, reading no truth.
//!
//! The joint posterior over the four parameters is a product grid: for each (offset, star sigma) pair one
//! attitude bank over (Q, R) ([`crate::pipeline::attitude::bank::identify`]) runs on the recorded gyro with the star
//! readings placed on its clock by that offset ([`mmae_core::model::simulate::readings_on_gyro_clock`]: each
//! filter propagates to a reading's time and updates there), and its evidence `Z` (the marginal likelihood of the star
//! innovations under a uniform prior over its grid) weighs it: `p(offset, sigma, Q, R | data) ∝ Z(offset,
//! sigma) p(Q, R | offset, sigma, data)`, every bank over the same (Q, R) grid, so the joint weight is each
//! hypothesis' likelihood (Bayes' rule over a uniform prior on the product grid, in each axis' scale).
//!
//! Round 0 is the coarse grid the user chose (`--att-grid`, `--att-q-range`, `--att-r-range`,
//! `--att-star-sigmas`) at the offset estimated from the gyro and the star readings
//! ([`crate::pipeline::attitude::offset::from_stars`]), whose standard error sets the first offset range. Each later round
//! lays every searched axis anew from the last round's marginal: mean +- [`HALF_WIDTH`] standard
//! deviations, and at least the neighbours of its largest point (a unimodal posterior peaks between
//! them; where the grid does not resolve it, its mean and sd are off by up to half a step),
//! [`POINTS`] points ([`POINTS_PER_BANK`] and [`HALF_WIDTH_PER_BANK`] for the offset and the star sigma, each point of which is a bank); an axis whose mass runs into an end of its range (the end point's marginal above
//! [`EDGE_SHARE`] of the largest, and, where the grid does not resolve it, the largest itself) is
//! widened there, up to its physical limit ([`Limits`]), where it is reported as bounded: by the range's
//! width where the largest point is that end (the mass lies beyond it), else to the mean +- the half
//! width and at least a step past the end (a tail cut off). (Before these rules a posterior narrower than
//! its grid alternated between a coarse grid and a fine one until the round limit: the fine one, laid
//! from the coarse one's moments, missed its peak or cut its tails, and widening by the width laid the
//! coarse one again.) The search stops when every searched axis is resolved
//! (its posterior standard deviation at least [`RESOLVED_STEPS`] of its grid step: the +-2 sigma span covers
//! 3 steps or more) or bounded, or after `max_rounds` refinements.
use crate::pipeline::attitude::bank::{self as ab, BankRun};
use crate::pipeline::attitude::offset::StarOffset;
use crate::pipeline::identify::bank::Identification;
use crate::Result;
use mmae_core::bank::Grid;
use mmae_core::model::simulate::{readings_on_gyro_clock, StarReading};
use mmae_core::model::Recording;

/// Points per refined (Q, R) axis, and the refined range's half-width in posterior standard deviations
/// (the ends then hold e^-8 of the peak; a step is one standard deviation).
pub const POINTS: usize = 9;
pub const HALF_WIDTH: f64 = 4.0;
/// The same for the offset and star-sigma axes, each point of which costs a bank (the ends at e^-6.1 of
/// the peak; a step is 1.17 standard deviations, so +-2 sigma still spans 3.4 steps).
pub const POINTS_PER_BANK: usize = 7;
pub const HALF_WIDTH_PER_BANK: f64 = 3.5;
/// An end point whose marginal exceeds this share of the largest means the mass runs into that end.
pub const EDGE_SHARE: f64 = 0.01;
/// An axis is resolved when its posterior standard deviation is at least this many grid steps.
pub const RESOLVED_STEPS: f64 = 0.75;

/// How an axis is spaced: offsets linearly \[s\], the noise parameters in their logarithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    Linear,
    Log,
}

/// The physical range each axis may widen to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Gyro offset \[s\].
    pub offset_s: (f64, f64),
    /// Star-tracker sigma the filters assume \[rad\].
    pub sigma_rad: (f64, f64),
    /// Q [(rad/s)^2 per step]: below 1e-24 a bias moves by 1e-12 rad/s in a step; 1e-2 is a bias that
    /// wanders by 0.1 rad/s each step, beyond any gyro's effective noise.
    pub q: (f64, f64),
    /// R [(rad/s)^2]: 1e-12 (1e-6 rad/s per sample, below navigation-grade gyros) to 10 (3 rad/s).
    pub r: (f64, f64),
}

impl Limits {
    pub const DEFAULT: Limits = Limits {
        offset_s: (-crate::pipeline::attitude::offset::MAX_OFFSET_S, crate::pipeline::attitude::offset::MAX_OFFSET_S),
        sigma_rad: (1e-6, 0.1),
        q: (1e-24, 1e-2),
        r: (1e-12, 10.0),
    };
}

/// One parameter of the search: its points in the current round.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    pub name: &'static str,
    /// Unit of the values, for tables.
    pub unit: &'static str,
    /// Points, ascending.
    pub points: Vec<f64>,
    pub scale: Scale,
    pub limits: (f64, f64),
    /// Given by the user (or not resolvable): never refined.
    pub fixed: bool,
    /// Points and half-width [posterior sd] of a refined range.
    pub refine: (usize, f64),
}

impl Axis {
    fn coord(&self, v: f64) -> f64 {
        match self.scale {
            Scale::Linear => v,
            Scale::Log => v.ln(),
        }
    }
    fn value(&self, c: f64) -> f64 {
        match self.scale {
            Scale::Linear => c,
            Scale::Log => c.exp(),
        }
    }
    /// The finest grid step the search lays, in the axis' coordinate: 1e-4 of ln x on a log axis (0.01 %),
    /// 1e-7 of the unit on a linear one (0.1 us of a time offset): finer is beyond any estimate's meaning.
    fn finest_step(&self) -> f64 {
        match self.scale {
            Scale::Linear => 1e-7,
            Scale::Log => 1e-4,
        }
    }
    /// The grid step in the axis' coordinate (0 for a single point).
    pub fn step(&self) -> f64 {
        let n = self.points.len();
        if n < 2 {
            0.0
        } else {
            (self.coord(self.points[n - 1]) - self.coord(self.points[0])) / (n - 1) as f64
        }
    }
    fn lay(&mut self, lo: f64, hi: f64, n: usize) {
        let (lo, hi) = (lo.max(self.coord(self.limits.0)), hi.min(self.coord(self.limits.1)));
        self.points =
            (0..n).map(|i| self.value(if n == 1 { 0.5 * (lo + hi) } else { lo + (hi - lo) * i as f64 / (n - 1) as f64 })).collect();
    }
}

/// Which end of its range an axis' posterior runs into, at the axis' physical limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Edge {
    Low,
    High,
    /// Both ends: the record does not identify it within the physical range.
    Both,
}

/// One parameter's marginal posterior on the final grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Marginal {
    pub name: &'static str,
    pub unit: &'static str,
    /// Posterior mean (log axes: the geometric mean exp(E[ln x])).
    pub mean: f64,
    /// Posterior standard deviation: in the value's unit (linear axes) or of ln x (log axes).
    pub sd: f64,
    /// The grid point with the largest marginal mass.
    pub peak: f64,
    /// 2.5 % and 97.5 % quantiles (linear between grid points).
    pub lo95: f64,
    pub hi95: f64,
    /// The grid step, in the coordinate of `sd`.
    pub step: f64,
    /// Grid steps the +-2 sigma span covers (4 sd / step; infinite for a fixed axis).
    pub steps_spanned: f64,
    /// Set when the mass runs into an end of the range at the physical limit: the data give only a bound.
    pub bounded: Option<Edge>,
    pub fixed: bool,
    pub scale: Scale,
}

impl Marginal {
    /// Whether the grid resolves it: fixed, bounded, or at least 3 steps under +-2 sigma.
    pub fn resolved(&self) -> bool {
        self.fixed || self.bounded.is_some() || self.steps_spanned >= 4.0 * RESOLVED_STEPS - 1e-9
    }

    /// How a table states it, e.g. "1.23e-3 [1.20e-3, 1.26e-3]" or "bounded: < 3.1e-15 (95 %)".
    pub fn words(&self) -> String {
        if self.fixed {
            return format!("{:.4e} {} (fixed)", self.mean, self.unit);
        }
        match self.bounded {
            Some(Edge::Low) => {
                format!("bounded: < {:.3e} {} (97.5 %; the mass runs to the range's floor at its physical limit)", self.hi95, self.unit)
            }
            Some(Edge::High) => {
                format!("bounded: > {:.3e} {} (2.5 %; the mass runs to the range's top at its physical limit)", self.lo95, self.unit)
            }
            Some(Edge::Both) => {
                format!("not identified: the mass spans the physical range {:.1e} to {:.1e} {}", self.lo95, self.hi95, self.unit)
            }
            None => format!("{:.4e} [{:.4e}, {:.4e}] {}", self.mean, self.lo95, self.hi95, self.unit),
        }
    }

    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "mean": self.mean, "sd": self.sd, "sd_of": if self.scale == Scale::Log { "ln" } else { "value" },
            "lo95": self.lo95, "hi95": self.hi95, "grid_step": self.step, "steps_spanned": if self.steps_spanned.is_finite() { serde_json::json!(self.steps_spanned) } else { serde_json::Value::Null },
            "bounded": self.bounded, "fixed": self.fixed, "resolved": self.resolved(), "unit": self.unit,
        })
    }
}

/// One round of the search.
#[derive(Debug, Clone, PartialEq)]
pub struct Round {
    pub hypotheses: usize,
    pub seconds: f64,
    /// Each axis' (first point, last point, count).
    pub ranges: Vec<(f64, f64, usize)>,
}

/// The search's result.
pub struct AttitudeSearch {
    /// The final round's axes: offset \[s\], star sigma \[rad\], Q, R.
    pub axes: [Axis; 4],
    /// The joint posterior on the final grid, index ((it * n_sigma + is) * n_q + iq) * n_r + ir.
    pub posterior: Vec<f64>,
    pub marginals: [Marginal; 4],
    /// The joint MAP: offset \[s\], star sigma \[rad\], Q, R, and its probability.
    pub map: [f64; 4],
    pub map_p: f64,
    /// The MAP (offset, sigma) bank, run again: its (Q, R) posterior and online schedule.
    pub id: Identification,
    pub rounds: Vec<Round>,
    /// Whether every searched axis ended resolved or bounded before the round limit.
    pub converged: bool,
    /// The offset estimated from the stars before the bank (None where given or not estimable).
    pub star_offset: Option<StarOffset>,
    /// The filter model's evidence at the MAP offset \[nats\]: ln of the star innovations' likelihood
    /// integrated over the searched (star sigma, Q, R) under a prior of unit density in each axis' scale
    /// (ln sigma, ln Q, ln R), by the final grid's Riemann sum. Two filter models searched at one offset
    /// compare by it (the common prior's volume cancels); it holds where the grid covers the posterior.
    pub ln_evidence: f64,
}

impl AttitudeSearch {
    pub fn hypotheses_total(&self) -> usize {
        self.rounds.iter().map(|r| r.hypotheses).sum()
    }
    pub fn seconds(&self) -> f64 {
        self.rounds.iter().map(|r| r.seconds).sum()
    }
}

/// Where the search starts.
pub struct Start {
    /// Offset: a fixed value \[s\] (given, or not resolvable), or the star estimate to refine around.
    pub offset: OffsetStart,
    pub sigmas: Vec<f64>,
    /// Whether the star sigma is searched (false: `--att-star-sigmas off`).
    pub sigma_searched: bool,
    pub grid_q: Vec<f64>,
    pub grid_r: Vec<f64>,
    pub limits: Limits,
    /// Refinement rounds after round 0 at most (0: round 0 alone).
    pub max_rounds: usize,
    /// Points and half-width [posterior sd] of the refined star-sigma, Q and R axes, in place of
    /// ([`POINTS_PER_BANK`], [`HALF_WIDTH_PER_BANK`]) and ([`POINTS`], [`HALF_WIDTH`]) (a costlier filter's
    /// search near a known posterior).
    pub refine: Option<(usize, f64)>,
}

/// Where the search's offset axis begins: fixed at a value \[s\], or refined from the star-reading estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OffsetStart {
    Fixed(f64),
    Refine(StarOffset),
}

fn joint_grid(axes: &[Axis; 4]) -> Result<Grid> {
    let (q, r) = (&axes[2].points, &axes[3].points);
    let mut g = Grid::log_spaced(q.len(), r.len(), (q[0], q[q.len() - 1]), (r[0], r[r.len() - 1]))?;
    // exact points (log_spaced recomputes them; keep the axes' own values)
    g.q_axis = q.clone();
    g.r_axis = r.clone();
    for (i, (gq, gr)) in g.q.iter_mut().zip(g.r.iter_mut()).enumerate() {
        *gq = q[i / r.len()];
        *gr = r[i % r.len()];
    }
    Ok(g)
}

/// Runs one round: a bank per (offset, sigma) pair (`stars` on the reference clock); returns the joint
/// posterior, the round's record and ln of the hypotheses' summed likelihood.
fn run_round(rec: &Recording, stars: &[StarReading], axes: &[Axis; 4], run: &BankRun) -> Result<(Vec<f64>, Round, f64)> {
    let t0 = std::time::Instant::now();
    let grid = joint_grid(axes)?;
    let m = grid.len();
    let mut lw = Vec::with_capacity(axes[0].points.len() * axes[1].points.len() * m);
    for &tau in &axes[0].points {
        let on_gyro = readings_on_gyro_clock(&rec.t, stars, tau);
        for &sigma in &axes[1].points {
            let id = ab::identify(rec, &on_gyro, grid.clone(), String::new(), sigma, run)?;
            let z = id.ln_evidence.unwrap_or(f64::NEG_INFINITY);
            lw.extend(id.posterior.iter().map(|p| z + p.ln()));
        }
    }
    let s = mmae_core::stats::log_sum_exp(&lw);
    let post: Vec<f64> = lw.iter().map(|x| (x - s).exp()).collect();
    // a bank's ln Z is ln of its hypotheses' mean likelihood: lw is ln L - ln m
    let ln_sum = s + (m as f64).ln();
    let round = Round {
        hypotheses: post.len(),
        seconds: t0.elapsed().as_secs_f64(),
        ranges: axes.iter().map(|a| (a.points[0], a.points[a.points.len() - 1], a.points.len())).collect(),
    };
    Ok((post, round, ln_sum))
}

/// The marginal masses of axis `d` of the joint posterior.
fn marginal_masses(axes: &[Axis; 4], post: &[f64], d: usize) -> Vec<f64> {
    let n: Vec<usize> = axes.iter().map(|a| a.points.len()).collect();
    let mut out = vec![0.0; n[d]];
    for (i, p) in post.iter().enumerate() {
        let idx = [i / (n[1] * n[2] * n[3]), (i / (n[2] * n[3])) % n[1], (i / n[3]) % n[2], i % n[3]];
        out[idx[d]] += p;
    }
    out
}

/// A quantile of point masses `w` at `x` (ascending), linear between points.
fn quantile(x: &[f64], w: &[f64], q: f64) -> f64 {
    let total: f64 = w.iter().sum();
    let mut acc = 0.0;
    for i in 0..x.len() {
        let next = acc + w[i] / total;
        if next >= q {
            if i == 0 {
                return x[0];
            }
            let f = if w[i] > 0.0 { (q - acc) / (w[i] / total) } else { 0.0 };
            return x[i - 1] + (x[i] - x[i - 1]) * f;
        }
        acc = next;
    }
    x[x.len() - 1]
}

fn marginal(axis: &Axis, w: &[f64]) -> (Marginal, (bool, bool)) {
    let c: Vec<f64> = axis.points.iter().map(|&v| axis.coord(v)).collect();
    let total: f64 = w.iter().sum();
    let mean_c: f64 = c.iter().zip(w).map(|(x, p)| x * p).sum::<f64>() / total;
    let var: f64 = c.iter().zip(w).map(|(x, p)| (x - mean_c).powi(2) * p).sum::<f64>() / total;
    let (ipeak, peak) = w.iter().copied().enumerate().fold((0, 0.0), |b, (i, x)| if x > b.1 { (i, x) } else { b });
    let n = w.len();
    let edges = (n > 1 && w[0] > EDGE_SHARE * peak, n > 1 && w[n - 1] > EDGE_SHARE * peak);
    let near = |a: f64, b: f64| (axis.coord(a) - axis.coord(b)).abs() <= 1e-9 * (1.0 + axis.coord(b).abs());
    let at_limit = (near(axis.points[0], axis.limits.0), near(axis.points[n - 1], axis.limits.1));
    let bounded = if axis.fixed {
        None
    } else if edges.0 && at_limit.0 && edges.1 && at_limit.1 {
        Some(Edge::Both)
    } else if edges.0 && at_limit.0 {
        Some(Edge::Low)
    } else if edges.1 && at_limit.1 {
        Some(Edge::High)
    } else {
        None
    };
    let step = axis.step();
    let sd = var.sqrt();
    let m = Marginal {
        name: axis.name,
        unit: axis.unit,
        mean: axis.value(mean_c),
        sd,
        peak: axis.points[ipeak],
        lo95: axis.value(quantile(&c, w, 0.025)),
        hi95: axis.value(quantile(&c, w, 0.975)),
        step,
        steps_spanned: if step > 0.0 { 4.0 * sd / step } else { f64::INFINITY },
        bounded,
        fixed: axis.fixed,
        scale: axis.scale,
    };
    (m, edges)
}

/// Lays `axis` anew from its marginal (module docs); returns whether it changed.
fn refine(axis: &mut Axis, m: &Marginal, edges: (bool, bool), first_sd: Option<f64>) -> bool {
    if axis.fixed {
        return false;
    }
    let n = axis.points.len();
    // whether the largest point is an end (the mass lies beyond it)
    let at_end = (m.peak == axis.points[0], m.peak == axis.points[n - 1]);
    // a grid that does not resolve the posterior runs into an end only where its largest point is that
    // end: otherwise the peak lies between that point's neighbours, inside the range (the range laid below
    // keeps them), and the end's mass is a coarse step's tail, not mass beyond the range
    let edges = if n > 1 && !m.resolved() { (edges.0 && at_end.0, edges.1 && at_end.1) } else { edges };
    if n > 1 {
        // a bounded end stays; refine only where the other end is an edge too
        let open_edge = match m.bounded {
            Some(Edge::Low) => edges.1,
            Some(Edge::High) => edges.0,
            Some(Edge::Both) => false,
            None => edges.0 || edges.1,
        };
        if !open_edge && (m.resolved() || m.bounded.is_some()) {
            return false;
        }
    }
    let (lo0, hi0) = (axis.coord(axis.points[0]), axis.coord(axis.points[n - 1]));
    let width = (hi0 - lo0).max(1e-12);
    let centre = axis.coord(m.mean);
    let sd = first_sd.unwrap_or(m.sd).max(m.step / 4.0);
    // the range: at least the largest point's neighbours (a unimodal marginal peaks between them; where
    // the grid does not resolve it, its mean and sd are off by up to half a step, and a range laid from
    // them alone can miss the peak). An end the mass runs into: past it by the range's width where the
    // largest point is that end; else the marginal's tail is cut there, and the range is its mean +- the
    // half width, at least a step past the end (widening by the width would lay a grid too coarse for
    // the posterior, which the next round would narrow to this one again). (`m.step` is 0 for one point.)
    let (peak, step) = (axis.coord(m.peak), m.step);
    let (lo, hi) = (
        match (edges.0, at_end.0) {
            (true, true) => lo0 - width,
            (true, false) => (centre - axis.refine.1 * sd).min(lo0 - step),
            _ => (centre - axis.refine.1 * sd).min(peak - step),
        },
        match (edges.1, at_end.1) {
            (true, true) => hi0 + width,
            (true, false) => (centre + axis.refine.1 * sd).max(hi0 + step),
            _ => (centre + axis.refine.1 * sd).max(peak + step),
        },
    );
    // a posterior narrower than any grid (a likelihood peaked at one point) would shrink the range round
    // after round: no step finer than the axis' resolution floor
    if axis.refine.0 > 1 && (hi - lo) / ((axis.refine.0 - 1) as f64) < axis.finest_step() {
        return false;
    }
    let before = axis.clone();
    axis.lay(lo, hi, axis.refine.0);
    // a range that moved by less than a quarter of a grid step is the same grid: the search has converged
    // on this axis (without this, rounding in the marginals' moments moves the points a little every round,
    // and a large --att-refine ran round after round)
    let (n0, n1) = (before.points.len(), axis.points.len());
    if n0 == n1 && n0 > 1 {
        let step = (hi0 - lo0) / (n0 - 1) as f64;
        let moved = |a: f64, b: f64| (before.coord(a) - axis.coord(b)).abs() > SAME_GRID_STEPS * step;
        if !moved(before.points[0], axis.points[0]) && !moved(before.points[n0 - 1], axis.points[n1 - 1]) {
            *axis = before;
            return false;
        }
    }
    true
}

/// How far (in grid steps) a refined range's ends may move and the grid still count as unchanged.
const SAME_GRID_STEPS: f64 = 0.25;

const PER_BANK: (usize, f64) = (POINTS_PER_BANK, HALF_WIDTH_PER_BANK);
const PER_HYPOTHESIS: (usize, f64) = (POINTS, HALF_WIDTH);

/// Runs the search (module docs).
pub fn search(rec: &Recording, stars: &[StarReading], start: Start, run: &BankRun, progress: bool) -> Result<AttitudeSearch> {
    let lim = start.limits;
    let (offset0, star_offset) = match start.offset {
        OffsetStart::Fixed(v) => (
            Axis {
                name: "gyro offset",
                unit: "s",
                points: vec![v],
                scale: Scale::Linear,
                limits: lim.offset_s,
                fixed: true,
                refine: PER_BANK,
            },
            None,
        ),
        OffsetStart::Refine(e) => (
            Axis {
                name: "gyro offset",
                unit: "s",
                points: vec![e.offset_s],
                scale: Scale::Linear,
                limits: lim.offset_s,
                fixed: false,
                refine: PER_BANK,
            },
            Some(e),
        ),
    };
    let mut axes = [
        offset0,
        Axis {
            name: "star sigma",
            unit: "rad",
            points: start.sigmas.clone(),
            scale: Scale::Log,
            limits: lim.sigma_rad,
            fixed: !start.sigma_searched,
            refine: start.refine.unwrap_or(PER_BANK),
        },
        Axis {
            name: "Q",
            unit: "(rad/s)^2/step",
            points: start.grid_q.clone(),
            scale: Scale::Log,
            limits: lim.q,
            fixed: false,
            refine: start.refine.unwrap_or(PER_HYPOTHESIS),
        },
        Axis {
            name: "R",
            unit: "(rad/s)^2",
            points: start.grid_r.clone(),
            scale: Scale::Log,
            limits: lim.r,
            fixed: false,
            refine: start.refine.unwrap_or(PER_HYPOTHESIS),
        },
    ];
    let mut rounds = Vec::new();
    let mut converged = false;
    let (mut post, r0, mut ln_sum) = run_round(rec, stars, &axes, run)?;
    let say = |i: usize, r: &Round| {
        if progress {
            eprintln!("attitude bank: round {i}, {} hypotheses over (offset, star sigma, Q, R), {:.1} s", r.hypotheses, r.seconds);
        }
    };
    say(0, &r0);
    rounds.push(r0);
    for round in 1..=start.max_rounds {
        let mut changed = false;
        for d in 0..4 {
            let w = marginal_masses(&axes, &post, d);
            let (m, edges) = marginal(&axes[d], &w);
            // the offset's first spread is the star estimate's (round 0 has one offset)
            let first = (d == 0 && axes[0].points.len() == 1).then(|| star_offset.map(|e| e.se_s)).flatten();
            changed |= refine(&mut axes[d], &m, edges, first);
        }
        if !changed {
            converged = true;
            break;
        }
        let (p, r, l) = run_round(rec, stars, &axes, run)?;
        say(round, &r);
        (post, ln_sum) = (p, l);
        rounds.push(r);
    }
    let marginals: [Marginal; 4] = std::array::from_fn(|d| marginal(&axes[d], &marginal_masses(&axes, &post, d)).0);
    converged |= marginals.iter().all(Marginal::resolved);
    let (imap, &map_p) = post.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).expect("a non-empty grid");
    let n: Vec<usize> = axes.iter().map(|a| a.points.len()).collect();
    let idx = [imap / (n[1] * n[2] * n[3]), (imap / (n[2] * n[3])) % n[1], (imap / n[3]) % n[2], imap % n[3]];
    let map: [f64; 4] = std::array::from_fn(|d| axes[d].points[idx[d]]);
    let on_gyro = readings_on_gyro_clock(&rec.t, stars, map[0]);
    let how = format!(
        "{} x {} (Q, R) log-spaced over Q {:.3e}:{:.3e}, R {:.3e}:{:.3e} at offset {:.3} ms, star sigma {:.3e} rad (the MAP of a {}-round search)",
        n[2],
        n[3],
        axes[2].points[0],
        axes[2].points[n[2] - 1],
        axes[3].points[0],
        axes[3].points[n[3] - 1],
        map[0] * 1e3,
        map[1],
        rounds.len()
    );
    let id = ab::identify(rec, &on_gyro, joint_grid(&axes)?, how, map[1], &BankRun { progress: false, ..*run })?;
    // the evidence at the MAP offset: the likelihood summed over that offset's (sigma, Q, R) points times
    // the cell (each searched axis' step in its scale), the grid's Riemann sum of the integral
    let at_offset: f64 = post.iter().skip(idx[0] * n[1] * n[2] * n[3]).take(n[1] * n[2] * n[3]).sum();
    let cell: f64 = axes[1..].iter().map(|a| a.step()).filter(|&h| h > 0.0).map(f64::ln).sum();
    let ln_evidence = ln_sum + at_offset.ln() + cell;
    Ok(AttitudeSearch { axes, posterior: post, marginals, map, map_p, id, rounds, converged, star_offset, ln_evidence })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The quantile of point masses: uniform masses at 0..=4 put the median at the middle point and the
    /// 2.5 % quantile inside the first cell.
    #[test]
    fn quantile_of_point_masses() {
        let x = [0.0, 1.0, 2.0, 3.0, 4.0];
        let w = [1.0; 5];
        assert!((quantile(&x, &w, 0.5) - 1.5).abs() < 1e-12, "{}", quantile(&x, &w, 0.5));
        assert_eq!(quantile(&x, &w, 0.1), 0.0);
        assert!((quantile(&x, &w, 1.0) - 4.0).abs() < 1e-12);
    }

    /// A Gaussian marginal laid over +-4 sd on 9 points spans 4 steps and is resolved; one inside a single
    /// cell is not and is laid anew over +- one step of its centre; one whose mass runs into the floor at the
    /// physical limit is bounded there.
    #[test]
    fn marginals_and_refinement() {
        let mut a = Axis {
            name: "x",
            unit: "",
            points: (0..9).map(|i| -4.0 + i as f64).collect(),
            scale: Scale::Linear,
            limits: (-100.0, 100.0),
            fixed: false,
            refine: PER_HYPOTHESIS,
        };
        let w: Vec<f64> = a.points.iter().map(|x| (-0.5 * x * x).exp()).collect();
        let (m, e) = marginal(&a, &w);
        assert!((m.sd - 1.0).abs() < 0.01 && m.resolved() && e == (false, false), "{m:?}");
        assert!(!refine(&mut a, &m, e, None));
        let one: Vec<f64> = a.points.iter().map(|&x| if x == 1.0 { 1.0 } else { 0.0 }).collect();
        let (m1, e1) = marginal(&a, &one);
        assert!(!m1.resolved());
        assert!(refine(&mut a, &m1, e1, None));
        assert!((a.points[0] - 0.0).abs() < 1e-12 && (a.points[8] - 2.0).abs() < 1e-12, "{:?}", a.points);
        let mut b = Axis {
            name: "q",
            unit: "",
            points: vec![1e-24, 1e-20, 1e-16, 1e-12],
            scale: Scale::Log,
            limits: (1e-24, 1.0),
            fixed: false,
            refine: PER_HYPOTHESIS,
        };
        let flat = [1.0, 1.0, 0.9, 1e-6];
        let (mb, eb) = marginal(&b, &flat);
        assert_eq!(mb.bounded, Some(Edge::Low));
        assert!(eb.0);
        refine(&mut b, &mb, eb, None);
        assert_eq!(b.points[0], 1e-24, "the floor stays at the limit");
        // a range laid anew within a quarter step of the current one is the same grid: refine says nothing
        // changed and keeps the points (the search then stops instead of laying almost the same grid round
        // after round); a range that moves further is laid
        let mut c = Axis { points: (0..9).map(|i| -4.0 + i as f64).collect(), ..a.clone() };
        let laid = c.points.clone();
        let near = Marginal { mean: 0.01, sd: 0.1, steps_spanned: 0.4, bounded: None, ..m1.clone() };
        assert!(!near.resolved());
        assert!(!refine(&mut c, &near, (false, false), Some(1.0)));
        assert_eq!(c.points, laid);
        assert!(refine(&mut c, &near, (false, false), Some(1.5)));
        assert!((c.points[8] - 6.01).abs() < 1e-12, "{:?}", c.points);
        // a posterior narrower than the resolution floor leaves the axis as it is
        let spike = Marginal { mean: 0.01, sd: 1e-12, peak: 0.01, step: 1e-9, steps_spanned: 0.0, bounded: None, ..m1.clone() };
        let mut d = Axis { points: (0..9).map(|i| i as f64 * 1e-8).collect(), ..a.clone() };
        let kept = d.points.clone();
        assert!(!refine(&mut d, &spike, (false, false), None));
        assert_eq!(d.points, kept);
    }

    /// The search's refinement of one axis on a Gaussian likelihood (mean `truth`, sd `sd`) from a grid
    /// of unit steps centred on 0, as the search runs it (until the axis is laid as it was): the final
    /// marginal, after at most `rounds` refinements.
    fn settle(refine_as: (usize, f64), truth: f64, sd: f64, rounds: usize) -> Marginal {
        let n = refine_as.0;
        let mut a = Axis {
            name: "x",
            unit: "",
            points: (0..n).map(|i| i as f64 - (n / 2) as f64).collect(),
            scale: Scale::Linear,
            limits: (-100.0, 100.0),
            fixed: false,
            refine: refine_as,
        };
        for _ in 0..=rounds {
            let w: Vec<f64> = a.points.iter().map(|x| (-0.5 * ((x - truth) / sd).powi(2)).exp()).collect();
            let (m, e) = marginal(&a, &w);
            if !refine(&mut a, &m, e, None) {
                return m;
            }
        }
        panic!("{refine_as:?}, sd {sd}, truth {truth}: still laid anew after {rounds} rounds: {:?}", a.points);
    }

    /// A Gaussian likelihood narrower than the first grid's step, its peak anywhere in a cell (21 places
    /// across one, 5 widths from 1/10 to 1/1.2 of the step, the 7-point banks' axes and the 9-point
    /// hypotheses' alike): within 3 refinements the search lays the same grid again (it stops), the
    /// posterior resolved on it and its mean within a tenth of a standard deviation of the truth, instead
    /// of alternating between a coarse and a fine grid. One beyond the range is followed there (widened
    /// past the end its mass runs into) and resolved.
    #[test]
    fn a_posterior_narrower_than_the_grid_is_resolved_without_cycling() {
        for refine_as in [PER_BANK, PER_HYPOTHESIS] {
            let inside = [0.1, 0.2, 0.37, 0.6, 0.83].into_iter().flat_map(|sd| (0..=20).map(move |k| (k as f64 / 20.0 + 0.013, sd, 3)));
            let beyond = [(4.5, 0.5, 6), (9.0, 0.3, 6), (-6.3, 2.0, 6)];
            for (truth, sd, rounds) in inside.chain(beyond) {
                let m = settle(refine_as, truth, sd, rounds);
                assert!(m.resolved(), "{refine_as:?}, sd {sd}, truth {truth}: {m:?}");
                assert!((m.mean - truth).abs() < 0.1 * sd, "{refine_as:?}, sd {sd}, truth {truth}: mean {}", m.mean);
            }
        }
    }
}
