//! The hypothesis set: a log-spaced n_Q x n_R grid or an explicit list of (Q, R) pairs.
use super::types::BankError;

/// Hypotheses (Q_i, R_i) [(rad/s)^2 per step]. For a grid, index i = iq * n_r + ir (Q varies slowest).
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Each hypothesis' Q [(rad/s)^2 per step].
    pub q: Vec<f64>,
    /// Each hypothesis' R [(rad/s)^2].
    pub r: Vec<f64>,
    /// (n_q, n_r) for a grid; `None` for a list.
    pub shape: Option<(usize, usize)>,
    /// The grid's Q axis (sorted ascending), for plots and neighbour lookups.
    pub q_axis: Vec<f64>,
    /// Its R axis (sorted ascending).
    pub r_axis: Vec<f64>,
}

fn check_positive(what: &str, v: f64) -> Result<(), BankError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(BankError::InvalidGrid(format!("{what} must be positive and finite, got {v}")))
    }
}

/// `n` log-spaced values from `lo` to `hi` inclusive (`n = 1` gives the geometric mean).
pub fn log_space(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if n == 1 {
        return vec![(lo * hi).sqrt()];
    }
    let (a, b) = (lo.ln(), hi.ln());
    (0..n).map(|i| (a + (b - a) * i as f64 / (n - 1) as f64).exp()).collect()
}

impl Grid {
    /// Log-spaced grid over [q_lo, q_hi] x [r_lo, r_hi], n_q x n_r points (the paper used 7 x 7).
    pub fn log_spaced(nq: usize, nr: usize, q_range: (f64, f64), r_range: (f64, f64)) -> Result<Grid, BankError> {
        if nq == 0 || nr == 0 {
            return Err(BankError::InvalidGrid(format!("grid {nq}x{nr} is empty")));
        }
        for (name, (lo, hi), n) in [("Q", q_range, nq), ("R", r_range, nr)] {
            check_positive(&format!("{name} range low end"), lo)?;
            check_positive(&format!("{name} range high end"), hi)?;
            if n > 1 && !(hi > lo) {
                return Err(BankError::InvalidGrid(format!(
                    "{name} range {lo:e}:{hi:e} is degenerate (high end must exceed low end for {n} points)"
                )));
            }
        }
        let qa = log_space(q_range.0, q_range.1, nq);
        let ra = log_space(r_range.0, r_range.1, nr);
        let mut q = Vec::with_capacity(nq * nr);
        let mut r = Vec::with_capacity(nq * nr);
        for &qi in &qa {
            for &ri in &ra {
                q.push(qi);
                r.push(ri);
            }
        }
        Ok(Grid { q, r, shape: Some((nq, nr)), q_axis: qa, r_axis: ra })
    }

    /// A grid spanning `decades` in each parameter, centred (in log) on (q0, r0), n x n.
    pub fn centred(n: usize, q0: f64, r0: f64, decades: f64) -> Result<Grid, BankError> {
        let h = 10f64.powf(decades / 2.0);
        Grid::log_spaced(n, n, (q0 / h, q0 * h), (r0 / h, r0 * h))
    }

    /// An explicit list of hypotheses.
    pub fn from_list(pairs: &[(f64, f64)]) -> Result<Grid, BankError> {
        if pairs.is_empty() {
            return Err(BankError::InvalidGrid("hypothesis list is empty".into()));
        }
        for (i, &(q, r)) in pairs.iter().enumerate() {
            check_positive(&format!("hypothesis {i} Q"), q)?;
            check_positive(&format!("hypothesis {i} R"), r)?;
        }
        let mut qa: Vec<f64> = pairs.iter().map(|p| p.0).collect();
        let mut ra: Vec<f64> = pairs.iter().map(|p| p.1).collect();
        qa.sort_by(f64::total_cmp);
        qa.dedup();
        ra.sort_by(f64::total_cmp);
        ra.dedup();
        Ok(Grid { q: pairs.iter().map(|p| p.0).collect(), r: pairs.iter().map(|p| p.1).collect(), shape: None, q_axis: qa, r_axis: ra })
    }

    /// Hypotheses in the grid.
    pub fn len(&self) -> usize {
        self.q.len()
    }
    /// No hypothesis.
    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }
    /// Index of the hypothesis nearest (in log distance) to (q, r).
    pub fn nearest(&self, q: f64, r: f64) -> usize {
        let d = |i: usize| (self.q[i] / q).ln().powi(2) + (self.r[i] / r).ln().powi(2);
        (0..self.len()).min_by(|&a, &b| d(a).total_cmp(&d(b))).unwrap_or(0)
    }
}

/// Parses "NQxNR" (e.g. "7x7").
pub fn parse_shape(s: &str) -> Result<(usize, usize), String> {
    let (a, b) = s.split_once(['x', 'X']).ok_or_else(|| format!("grid '{s}' is not of the form NQxNR, e.g. 7x7"))?;
    let p = |t: &str| t.trim().parse::<usize>().map_err(|_| format!("grid '{s}': '{t}' is not a whole number"));
    let (nq, nr) = (p(a)?, p(b)?);
    if nq == 0 || nr == 0 {
        return Err(format!("grid '{s}' is empty"));
    }
    Ok((nq, nr))
}

/// Parses "LO:HI" with positive finite LO < HI.
pub fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s.split_once(':').ok_or_else(|| format!("range '{s}' is not of the form LO:HI, e.g. 1e-9:1e-6"))?;
    let p = |t: &str| t.trim().parse::<f64>().map_err(|_| format!("range '{s}': '{t}' is not a number"));
    let (lo, hi) = (p(a)?, p(b)?);
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > 0.0) {
        return Err(format!("range '{s}': both ends must be positive and finite"));
    }
    if hi < lo {
        return Err(format!("range '{s}': high end is below the low end"));
    }
    Ok((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_layout_and_spacing() {
        let g = Grid::log_spaced(7, 5, (1e-9, 1e-6), (1e-5, 1e-3)).unwrap();
        assert_eq!(g.len(), 35);
        assert_eq!(g.q[5 * 2 + 3], g.q_axis[2]);
        assert_eq!(g.r[5 * 2 + 3], g.r_axis[3]);
        assert!((g.q_axis[0] - 1e-9).abs() < 1e-21 && (g.q_axis[6] - 1e-6).abs() < 1e-18);
        let ratio = g.r_axis[1] / g.r_axis[0];
        for w in g.r_axis.windows(2) {
            assert!((w[1] / w[0] - ratio).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_grids_are_refused() {
        assert!(Grid::log_spaced(0, 7, (1e-9, 1e-6), (1e-5, 1e-3)).is_err());
        assert!(Grid::log_spaced(7, 7, (1e-6, 1e-6), (1e-5, 1e-3)).is_err());
        assert!(Grid::log_spaced(7, 7, (-1e-9, 1e-6), (1e-5, 1e-3)).is_err());
        assert!(Grid::log_spaced(7, 7, (1e-9, 1e-6), (0.0, 1e-3)).is_err());
        assert!(Grid::from_list(&[]).is_err());
        assert!(Grid::from_list(&[(1e-8, f64::NAN)]).is_err());
        assert!(parse_shape("7").is_err() && parse_shape("0x3").is_err() && parse_shape("axb").is_err());
        assert_eq!(parse_shape("64x32").unwrap(), (64, 32));
        assert!(parse_range("1e-3:1e-4").is_err() && parse_range("0:1").is_err() && parse_range("x").is_err());
    }
}
