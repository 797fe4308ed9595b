// Shared declarations of the bank's GPU layout; the Rust side is crates/mmae-core/src/bank/gpu/layout.rs, whose tests pin
// every struct's size and field offsets to these declarations.
//
// Hypothesis state lives in one f32 storage buffer per chunk as structure-of-arrays columns, each `stride`
// long (column c of hypothesis i at c * stride + i).
const COL_BX: u32 = 0u;  // bias estimate, x axis [rad/s]
const COL_BY: u32 = 1u;
const COL_BZ: u32 = 2u;
const COL_P: u32 = 3u;   // prior variance P^- for the next sample [(rad/s)^2]
const COL_LW: u32 = 4u;  // log weight, normalised lazily with Totals.sub / Params.floor_ln / Totals.post
const COL_Q: u32 = 5u;   // bias random-walk variance per step [(rad/s)^2]
const COL_R: u32 = 6u;   // measurement noise variance [(rad/s)^2]
const N_COLS: u32 = 7u;

// Workgroup size of every kernel; the CPU mirror (crates/mmae-core/src/bank/gpu/mirror/) uses the same tree.
const WG: u32 = 256u;
// Stand-in for -infinity (WGSL has no infinity literal): an empty slot, or "no floor".
const NEG_BIG: f32 = -3.0e38;
const NO_INDEX: u32 = 0xffffffffu;

// Per-chunk constants (uniform).
struct Params {
    n: u32,          // hypotheses in this chunk
    stride: u32,     // column stride of this chunk's `state`
    base: u32,       // global index of the chunk's first hypothesis
    part_base: u32,  // first partial record of this chunk
    k: u32,          // samples in the current block
    n_parts: u32,    // partial records over all chunks (read by the level-2 kernels)
    _pad0: u32,
    _pad1: u32,
    floor_ln: f32,   // ln(probability floor), or NEG_BIG for no floor
    inv_qref: f32,   // 1 / Q_ref: moments are taken of Q / Q_ref (Q_ref = the grid's geometric mean)
    inv_rref: f32,   // 1 / R_ref
    kind_f: f32,     // per kind: the bias kind's measurement dimension m (3, or 1 per axis); the attitude kind's star variance
    kind_u: u32,     // per kind: the calibrated attitude kind's states N (9 or 15)
    kind_f2: f32,    // per kind: the calibrated attitude kind's calibration random-walk variance per second
    _pad2: u32,
    _pad3: u32,
}

// One workgroup's partial reduction. The step kernel fills (m, idx, s): the running max of the raw log
// weights, its argmax and sum exp(lw - m). The moments kernel fills s and the weighted sums.
struct Partial {
    m: f32,
    idx: u32,
    s: f32,
    sq: f32,   // sum w (Q/Q_ref - cq)
    sq2: f32,  // sum w (Q/Q_ref - cq)^2
    sr: f32,   // sum w (R/R_ref - cr)
    sr2: f32,  // sum w (R/R_ref - cr)^2
    sbx: f32,  // sum w b
    sby: f32,
    sbz: f32,
    _pad0: f32,
    _pad1: f32,
}

// The bank's reduced state after a block: the normalisation constants the next block applies lazily, and
// the posterior moments (the only thing read back per block).
struct Totals {
    sub: f32,     // ln Z: log-sum-exp of the raw log weights
    post: f32,    // ln S2: log of sum exp(max(lw - sub, floor_ln)) (0 without a floor, up to rounding)
    cq: f32,      // centre of the Q moments (last block's E[Q] / Q_ref)
    cr: f32,      // centre of the R moments
    m: f32,       // max raw log weight
    map_idx: u32, // its global index (the lowest on ties)
    map_p: f32,   // its posterior probability
    s: f32,       // sum of the floored weights (= exp(post))
    q_mean: f32,  // E[Q] / Q_ref
    q_var: f32,   // Var[Q] / Q_ref^2
    r_mean: f32,  // E[R] / R_ref
    r_var: f32,   // Var[R] / R_ref^2
    bx: f32,      // E[b] - c [rad/s], c = the bias centre of this block (see step.wgsl)
    by: f32,
    bz: f32,
    shift: f32,      // quant(sub): what the next step subtracts from the stored log weights
    post_shift: f32, // quant(post)
    _pad0: f32,
    _pad1: f32,
    _pad2: f32,
}

// x rounded to a multiple of 2^-10. The stored log weights are shifted by quant(ln Z), not ln Z: for the
// O(10) values near the posterior's peak the subtraction is then exact, so repeated normalisation adds no
// rounding and two devices whose ln Z differ by an ulp shift by the same amount. The remainder (at most
// 2^-11 nats, common to all hypotheses) cancels in the next normalisation; only the floor sees it.
fn quant(x: f32) -> f32 {
    return round(x * 1024.0) / 1024.0;
}

// Log-sum-exp pair (m, s) merged with (m2, s2), keeping the argmax (lowest index on ties).
fn lse_merge(a: Partial, m2: f32, idx2: u32, s2: f32) -> Partial {
    var o = a;
    let mx = max(a.m, m2);
    o.s = a.s * exp(a.m - mx) + s2 * exp(m2 - mx);
    o.m = mx;
    if (m2 > a.m || (m2 == a.m && idx2 < a.idx)) {
        o.idx = idx2;
    }
    return o;
}

// The shared-memory tree every kernel ends with (the CPU mirror's `tree`): slot l merges slot l + h for
// h = WG/2, ..., 1, with barriers around each level. Call from uniform control flow, with the invocation's
// local index; every invocation gets the workgroup's result (slot 0).
var<workgroup> tree: array<Partial, WG>;

fn tree_lse(l: u32, mine: Partial) -> Partial {
    tree[l] = mine;
    workgroupBarrier();
    for (var h = WG / 2u; h > 0u; h = h >> 1u) {
        if (l < h) {
            let o = tree[l + h];
            tree[l] = lse_merge(tree[l], o.m, o.idx, o.s);
        }
        workgroupBarrier();
    }
    return tree[0];
}

fn tree_sum(l: u32, mine: Partial) -> Partial {
    tree[l] = mine;
    workgroupBarrier();
    for (var h = WG / 2u; h > 0u; h = h >> 1u) {
        if (l < h) {
            tree[l] = sum_merge(tree[l], tree[l + h]);
        }
        workgroupBarrier();
    }
    return tree[0];
}

fn empty_partial() -> Partial {
    return Partial(NEG_BIG, NO_INDEX, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
}

// Sums of the moment fields of two partials (s and the weighted sums).
fn sum_merge(a: Partial, b: Partial) -> Partial {
    var o = a;
    o.s = a.s + b.s;
    o.sq = a.sq + b.sq;
    o.sq2 = a.sq2 + b.sq2;
    o.sr = a.sr + b.sr;
    o.sr2 = a.sr2 + b.sr2;
    o.sbx = a.sbx + b.sbx;
    o.sby = a.sby + b.sby;
    o.sbz = a.sbz + b.sbz;
    return o;
}

// Natural log to about one ulp for positive normal x, from arithmetic alone so the CPU mirror computes the
// same bits. The builtin is not used: Vulkan allows it an absolute error of 2^-21 on [0.5, 2], and in the
// step kernel that error would repeat at every sample of a hypothesis (its S converges), tilting the
// posterior. x = m 2^e with m in [sqrt(1/2), sqrt(2)); ln m = 2 atanh(s), s = (m - 1)/(m + 1), |s| < 0.172,
// by its series to s^9 (truncation < 1e-9); e ln 2 in Cody-Waite halves so e * LN2_HI is exact.
const LN2_HI: f32 = 0.693359375;
const LN2_LO: f32 = -2.12194440e-4;
fn ln_acc(x: f32) -> f32 {
    let fe = frexp(x);
    var m = fe.fract;
    var e = f32(fe.exp);
    if (m < 0.70710677) {
        m = m * 2.0;
        e = e - 1.0;
    }
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let poly = s2 * (0.33333334 + s2 * (0.2 + s2 * (0.14285715 + s2 * 0.11111111)));
    return e * LN2_HI + (e * LN2_LO + (2.0 * s + 2.0 * s * poly));
}
