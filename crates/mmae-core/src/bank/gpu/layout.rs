//! The GPU bank's memory layout, shared by the wgpu engine and its f32 CPU mirror: the Pod structs that
//! mirror shaders/shared/bank_layout.wgsl (sizes and offsets pinned by tests against naga's layouter), the
//! structure-of-arrays columns, and how a bank is split into chunks.
use bytemuck::{Pod, Zeroable};

use crate::bank::grid::Grid;
use crate::bank::types::{BankConfig, Moments};

pub const COL_BX: usize = 0;
pub const COL_BY: usize = 1;
pub const COL_BZ: usize = 2;
pub const COL_P: usize = 3;
pub const COL_LW: usize = 4;
pub const COL_Q: usize = 5;
pub const COL_R: usize = 6;
/// f32 columns per hypothesis: bias x, y, z, P^-, log weight, Q, R.
pub const N_COLS: usize = 7;
/// Workgroup size of every kernel (`WG` in WGSL).
pub const WG: usize = 256;
/// WGSL's stand-in for -infinity.
pub const NEG_BIG: f32 = -3.0e38;
pub const NO_INDEX: u32 = u32::MAX;

/// GPU memory per hypothesis \[bytes\]: the state columns plus its share of the partial records.
pub const BYTES_PER_HYPOTHESIS: f64 = (N_COLS * 4) as f64 + std::mem::size_of::<Partial>() as f64 / WG as f64;

/// Per-chunk constants (WGSL `Params`, a uniform).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Params {
    pub n: u32,
    pub stride: u32,
    pub base: u32,
    pub part_base: u32,
    pub k: u32,
    pub n_parts: u32,
    pub _pad0: u32,
    pub _pad1: u32,
    pub floor_ln: f32,
    pub inv_qref: f32,
    pub inv_rref: f32,
    /// Per kind: the bias kind's measurement dimension m ([`crate::bank::BankConfig::axes`]); the attitude
    /// kind's star variance ([`attitude_params`]).
    pub kind_f: f32,
    /// Per kind: the calibrated attitude kind's states N ([`attitude_params`]).
    pub kind_u: u32,
    /// Per kind: the calibrated attitude kind's calibration random-walk variance per second [1/s].
    pub kind_f2: f32,
    pub _pad2: u32,
    pub _pad3: u32,
}

/// One workgroup's partial reduction (WGSL `Partial`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Partial {
    pub m: f32,
    pub idx: u32,
    pub s: f32,
    pub sq: f32,
    pub sq2: f32,
    pub sr: f32,
    pub sr2: f32,
    pub sbx: f32,
    pub sby: f32,
    pub sbz: f32,
    pub _pad0: f32,
    pub _pad1: f32,
}

impl Partial {
    pub const EMPTY: Partial = Partial {
        m: NEG_BIG,
        idx: NO_INDEX,
        s: 0.0,
        sq: 0.0,
        sq2: 0.0,
        sr: 0.0,
        sr2: 0.0,
        sbx: 0.0,
        sby: 0.0,
        sbz: 0.0,
        _pad0: 0.0,
        _pad1: 0.0,
    };
}

/// The bank's reduced state after a block (WGSL `Totals`); see the WGSL comments for each field.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Totals {
    pub sub: f32,
    pub post: f32,
    pub cq: f32,
    pub cr: f32,
    pub m: f32,
    pub map_idx: u32,
    pub map_p: f32,
    pub s: f32,
    pub q_mean: f32,
    pub q_var: f32,
    pub r_mean: f32,
    pub r_var: f32,
    pub bx: f32,
    pub by: f32,
    pub bz: f32,
    pub shift: f32,
    pub post_shift: f32,
    pub _pad0: f32,
    pub _pad1: f32,
    pub _pad2: f32,
}

/// One contiguous run of hypotheses held in one state buffer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chunk {
    /// Global index of the first hypothesis.
    pub base: usize,
    pub n: usize,
    /// Column stride (n rounded up to a multiple of 64, so columns start 256-byte aligned).
    pub stride: usize,
    /// First partial record.
    pub part_base: usize,
}

impl Chunk {
    pub fn workgroups(&self) -> usize {
        self.n.div_ceil(WG)
    }
    pub fn state_bytes(&self) -> u64 {
        (N_COLS * self.stride * 4) as u64
    }
}

/// Splits `n` hypotheses into chunks of at most `max_per_chunk` (a multiple of WG, at least WG).
pub fn plan_chunks(n: usize, max_per_chunk: usize) -> Vec<Chunk> {
    let max = (max_per_chunk / WG).max(1) * WG;
    let mut out = Vec::new();
    let (mut base, mut part_base) = (0, 0);
    while base < n {
        let len = max.min(n - base);
        let c = Chunk { base, n: len, stride: len.div_ceil(64) * 64, part_base };
        part_base += c.workgroups();
        base += len;
        out.push(c);
    }
    out
}

/// The most hypotheses one chunk may hold under a binding-size / buffer-size limit and the
/// 65535-workgroups-per-dimension dispatch limit.
pub fn max_chunk_for(max_binding_bytes: u64, max_workgroups: u32) -> usize {
    max_chunk_for_cols(max_binding_bytes, max_workgroups, N_COLS)
}

/// [`max_chunk_for`] for a state of `ncols` f32 columns.
pub fn max_chunk_for_cols(max_binding_bytes: u64, max_workgroups: u32, ncols: usize) -> usize {
    let by_bytes = (max_binding_bytes / (ncols as u64 * 4)) as usize / 64 * 64;
    let by_dispatch = max_workgroups as usize * WG;
    (by_bytes.min(by_dispatch) / WG) * WG
}

/// The attitude kind's state (shaders/attitude/step.wgsl): the bias kind's columns where the shared kernels
/// read them (bias 0-2, lw 4, Q 5, R 6), the quaternion w, x, y, z at [`ATT_QW`].., the covariance's upper
/// triangle (21 entries, row by row) at [`ATT_P0`]...
pub const ATT_QW: usize = 7;
pub const ATT_P0: usize = 11;
pub const ATT_COLS: usize = 32;

/// The calibrated attitude kind's state (shaders/attitude/calibrated.wgsl) for `N` states: the attitude
/// kind's columns up to the quaternion, the N - 6 calibration parameters at [`CAL_S0`].., then the
/// covariance's upper triangle (N (N + 1) / 2 entries, row by row).
pub const CAL_S0: usize = 11;

/// f32 columns per hypothesis of the calibrated attitude kind with `n` states.
pub const fn calibrated_cols(n: usize) -> usize {
    CAL_S0 + (n - 6) + n * (n + 1) / 2
}

/// f32 columns per hypothesis of the attitude bank started at `start` (6 states or calibrated).
pub fn attitude_cols(start: &crate::bank::attitude::AttitudeStart) -> usize {
    start.calibration.map_or(ATT_COLS, |c| calibrated_cols(6 + c.model.params()))
}

/// GPU memory per hypothesis of the attitude bank started at `start` \[bytes\].
pub fn attitude_bytes_per_hypothesis(start: &crate::bank::attitude::AttitudeStart) -> f64 {
    (attitude_cols(start) * 4) as f64 + std::mem::size_of::<Partial>() as f64 / WG as f64
}

/// Index of P\[i\]\[j\] in the 6-state upper triangle (step.wgsl's `ut`).
pub fn ut(i: usize, j: usize) -> usize {
    ut_n(i, j, 6)
}

/// Index of P\[i\]\[j\] (either order) in the upper triangle of an `n` x `n` matrix (calibrated.wgsl's `ut`).
pub fn ut_n(i: usize, j: usize, n: usize) -> usize {
    let (r, c) = if i <= j { (i, j) } else { (j, i) };
    r * (2 * n - r + 1) / 2 + (c - r)
}

/// Initial attitude state of one chunk: q = the first reading, b = 0, P = diag(sigma_star^2 I, sigma_b0^2 I)
/// (and sigma0^2 I for a calibration's parameters, which start at 0), lw = -ln N, and the chunk's Q and R.
pub fn initial_attitude_state(grid: &Grid, c: &Chunk, start: &crate::bank::attitude::AttitudeStart) -> Vec<f32> {
    let s = c.stride;
    let mut st = vec![0f32; attitude_cols(start) * s];
    let lw0 = -(grid.len() as f64).ln() as f32;
    let q = [start.q0.w, start.q0.i, start.q0.j, start.q0.k];
    // the covariance's diagonal, by state
    let (n, p0) = match start.calibration {
        None => (6, ATT_P0),
        Some(cal) => (6 + cal.model.params(), CAL_S0 + cal.model.params()),
    };
    let diag = |k: usize| match (k, start.calibration) {
        (0..=2, _) => start.sigma_star * start.sigma_star,
        (3..=5, _) => start.sigma_b0 * start.sigma_b0,
        (_, Some(cal)) => cal.sigma0 * cal.sigma0,
        _ => unreachable!("6 states without a calibration"),
    };
    for j in 0..c.n {
        st[COL_LW * s + j] = lw0;
        st[COL_Q * s + j] = grid.q[c.base + j] as f32;
        st[COL_R * s + j] = grid.r[c.base + j] as f32;
        for (k, v) in q.iter().enumerate() {
            st[(ATT_QW + k) * s + j] = *v as f32;
        }
        for k in 0..n {
            st[(p0 + ut_n(k, k, n)) * s + j] = diag(k) as f32;
        }
    }
    st
}

/// The attitude kind's extra constants in `Params`: the star variance in `kind_f`, the Student-t nu's bits
/// in `_pad0` (0 = Gaussian); for the calibrated filters the states in `kind_u` and the calibration's walk
/// variance per second in `kind_f2`.
pub fn attitude_params(p: &mut Params, start: &crate::bank::attitude::AttitudeStart) {
    p.kind_f = (start.sigma_star * start.sigma_star) as f32;
    p._pad0 = match start.likelihood {
        crate::bank::attitude::InnovationLikelihood::Gaussian => 0f32.to_bits(),
        crate::bank::attitude::InnovationLikelihood::StudentT { nu } => (nu as f32).to_bits(),
    };
    if let Some(cal) = start.calibration {
        p.kind_u = (6 + cal.model.params()) as u32;
        p.kind_f2 = (cal.walk * cal.walk) as f32;
    }
}

/// An attitude block as shaders/attitude/step.wgsl reads it: (gx, gy, gz, dt) and the reading (w, x, y, z), w = 2
/// when the sample has none.
pub fn pack_attitude_samples(block: &[crate::bank::attitude::AttitudeSample], out: &mut Vec<[f32; 4]>) {
    out.clear();
    for s in block {
        out.push([s.gyro[0] as f32, s.gyro[1] as f32, s.gyro[2] as f32, s.dt as f32]);
        out.push(match &s.star {
            Some(q) => [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
            None => [2.0, 0.0, 0.0, 0.0],
        });
    }
}

/// Reference scales for the moments: the geometric means of the grid's Q and R (so Q/Q_ref and its
/// square stay far from f32 underflow), and the f32 floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scales {
    pub q_ref: f64,
    pub r_ref: f64,
    pub floor_ln: f32,
    /// The bias kind's measurement dimension ([`crate::bank::BankConfig::axes`]).
    pub axes: usize,
}

impl Scales {
    pub fn new(grid: &Grid, cfg: &BankConfig) -> Scales {
        let gm = |v: &[f64]| (v.iter().map(|x| x.ln()).sum::<f64>() / v.len() as f64).exp();
        let floor_ln = if cfg.floor > 0.0 { cfg.floor.ln() as f32 } else { NEG_BIG };
        Scales { q_ref: gm(&grid.q), r_ref: gm(&grid.r), floor_ln, axes: cfg.axes }
    }

    pub fn params(&self, c: &Chunk, n_parts: usize, k: usize) -> Params {
        Params {
            n: c.n as u32,
            stride: c.stride as u32,
            base: c.base as u32,
            part_base: c.part_base as u32,
            k: k as u32,
            n_parts: n_parts as u32,
            _pad0: 0,
            _pad1: 0,
            floor_ln: self.floor_ln,
            inv_qref: (1.0 / self.q_ref) as f32,
            inv_rref: (1.0 / self.r_ref) as f32,
            kind_f: self.axes as f32, // the attitude kind overwrites it (attitude_params)
            kind_u: 0,
            kind_f2: 0.0,
            _pad2: 0,
            _pad3: 0,
        }
    }

    /// The totals before any data: uniform weights -ln N (stored in the state), no pending normalisation,
    /// moment centres at the reference scales.
    pub fn initial_totals(&self) -> Totals {
        let mut t = Totals::zeroed();
        t.cq = 1.0;
        t.cr = 1.0;
        t
    }

    /// The moments in physical units; `centre` is the bias centre of the block that produced `t`.
    pub fn moments(&self, t: &Totals, centre: [f64; 3]) -> Moments {
        Moments {
            q_mean: t.q_mean as f64 * self.q_ref,
            q2_mean: (t.q_var as f64 + (t.q_mean as f64).powi(2)) * self.q_ref * self.q_ref,
            r_mean: t.r_mean as f64 * self.r_ref,
            r2_mean: (t.r_var as f64 + (t.r_mean as f64).powi(2)) * self.r_ref * self.r_ref,
            b_mean: [t.bx as f64 + centre[0], t.by as f64 + centre[1], t.bz as f64 + centre[2]],
            map_index: t.map_idx as usize,
            map_p: t.map_p as f64,
        }
    }

    /// Normalised posterior of one hypothesis from its stored raw log weight (what the next step would
    /// apply lazily).
    pub fn posterior_of(&self, lw: f32, t: &Totals) -> f64 {
        let lf = if self.floor_ln == NEG_BIG { f64::NEG_INFINITY } else { self.floor_ln as f64 };
        ((lw as f64 - t.sub as f64).max(lf) - t.post as f64).exp()
    }
}

/// Initial SoA state of one chunk: b = 0, P^- = p0, lw = -ln N, and the chunk's Q and R.
pub fn initial_state(grid: &Grid, cfg: &BankConfig, c: &Chunk) -> Vec<f32> {
    let mut st = vec![0f32; N_COLS * c.stride];
    let lw0 = -(grid.len() as f64).ln() as f32;
    for j in 0..c.n {
        st[COL_P * c.stride + j] = cfg.p0 as f32;
        st[COL_LW * c.stride + j] = lw0;
        st[COL_Q * c.stride + j] = grid.q[c.base + j] as f32;
        st[COL_R * c.stride + j] = grid.r[c.base + j] as f32;
    }
    st
}

/// A block's samples as the step kernel reads them: (z - c, 1) or (0, 0, 0, 0) when missing, with the
/// subtraction in f64.
pub fn pack_samples(block: &[super::super::Sample], c: [f64; 3], out: &mut Vec<[f32; 4]>) {
    out.clear();
    out.extend(block.iter().map(|s| {
        if s.valid {
            [(s.z[0] - c[0]) as f32, (s.z[1] - c[1]) as f32, (s.z[2] - c[2]) as f32, 1.0]
        } else {
            [0.0; 4]
        }
    }));
}

/// The bias centre for the next block: the last block's E\[b\] (its centre plus the relative mean in `t`),
/// which is where the step kernel moves the stored biases.
pub fn next_centre(c: [f64; 3], t: &Totals) -> [f64; 3] {
    [c[0] + t.bx as f64, c[1] + t.by as f64, c[2] + t.bz as f64]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_cover_the_bank_once() {
        for (n, max) in [(1, 256), (49, 1 << 20), (1000, 256), (4096, 1500), (1_000_000, 300_000)] {
            let cs = plan_chunks(n, max);
            assert_eq!(cs.iter().map(|c| c.n).sum::<usize>(), n);
            let mut base = 0;
            let mut pb = 0;
            for c in &cs {
                assert_eq!(c.base, base);
                assert_eq!(c.part_base, pb);
                assert!(c.n <= max.max(WG) && c.stride >= c.n && c.stride % 64 == 0);
                base += c.n;
                pb += c.workgroups();
            }
        }
        assert_eq!(max_chunk_for(128 << 20, 65535), (128 << 20) / 28 / 256 * 256);
        assert_eq!(max_chunk_for(u64::MAX / 2, 100), 25600);
    }
}
