// Shared pieces of the attitude kernels (attitude/step.wgsl: the paper's 6-state filter; attitude/
// calibrated.wgsl: with the gyro's calibration as states), each the operations of bank::attitude::fast in
// its order (the 6-state kernel's f32 mirror, bank/gpu/mirror/attitude_step.rs, replays them). Import after
// bank_layout (ln_acc).

const LN_2PI: f32 = 1.8378770664093453;

fn qmul(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    // (w, x, y, z) Hamilton product, in the order of bank::attitude::fast
    return vec4<f32>(
        a.x * b.x - (a.y * b.y + a.z * b.z + a.w * b.w),
        a.x * b.y + b.x * a.y + (a.z * b.w - a.w * b.z),
        a.x * b.z + b.x * a.z + (a.w * b.y - a.y * b.w),
        a.x * b.w + b.x * a.w + (a.y * b.z - a.z * b.y));
}

// The star innovation y = log(q* (x) m) [rad], the shorter rotation.
fn star_error(q: vec4<f32>, m: vec4<f32>) -> vec3<f32> {
    var ew = q.x * m.x + (q.y * m.y + q.z * m.z + q.w * m.w);
    var ev = vec3<f32>(
        q.x * m.y - m.x * q.y - (q.z * m.w - q.w * m.z),
        q.x * m.z - m.x * q.z - (q.w * m.y - q.y * m.w),
        q.x * m.w - m.x * q.w - (q.y * m.z - q.z * m.y));
    if (ew < 0.0) {
        ew = -ew;
        ev = -ev;
    }
    let nv = sqrt(dot(ev, ev));
    var f = 2.0 / ew;
    if (nv >= 1e-8) {
        f = 2.0 * atan2(nv, ew) / nv;
    }
    return ev * f;
}

// The inverse of the symmetric 3 x 3 innovation covariance S (its upper triangle) by cofactors, its rows
// and determinant; ok false where S is not positive definite (its leading minors).
struct Sym3Inverse {
    r0: vec3<f32>,
    r1: vec3<f32>,
    r2: vec3<f32>,
    det: f32,
    ok: bool,
}

fn sym3_inverse(s00: f32, s01: f32, s02: f32, s11: f32, s12: f32, s22: f32) -> Sym3Inverse {
    let c00 = s11 * s22 - s12 * s12;
    let c01 = s02 * s12 - s01 * s22;
    let c02 = s01 * s12 - s02 * s11;
    let det = s00 * c00 + s01 * c01 + s02 * c02;
    var o: Sym3Inverse;
    o.det = det;
    o.ok = det > 0.0 && s00 > 0.0 && s00 * s11 - s01 * s01 > 0.0;
    if (!o.ok) {
        return o;
    }
    let inv_det = 1.0 / det;
    let c11 = s00 * s22 - s02 * s02;
    let c12 = s01 * s02 - s00 * s12;
    let c22 = s00 * s11 - s01 * s01;
    o.r0 = vec3<f32>(c00, c01, c02) * inv_det;
    o.r1 = vec3<f32>(c01, c11, c12) * inv_det;
    o.r2 = vec3<f32>(c02, c12, c22) * inv_det;
    return o;
}

// The update's correction: q (x) exp(v / 2), renormalised (the series below th = 1e-4).
fn correct(q: vec4<f32>, v: vec3<f32>) -> vec4<f32> {
    let th2 = dot(v, v);
    let th = sqrt(th2);
    var cq = 1.0 - th2 / 8.0 + th2 * th2 / 384.0;
    var sq = 0.5 - th2 / 48.0 + th2 * th2 / 3840.0;
    if (th >= 1e-4) {
        cq = cos(0.5 * th);
        sq = sin(0.5 * th) / th;
    }
    let o = qmul(q, vec4<f32>(cq, sq * v));
    return o / sqrt(dot(o, o));
}

// A reading's log-density: Gaussian, or (nu > 0) Student-t without its constant ln G((nu+3)/2) - ln G(nu/2)
// - 3/2 ln(nu pi), the same for every hypothesis, which cancels in the normalisation (the engine adds it
// to the evidence; the mirror leaves it out too).
fn star_log_density(det: f32, nis: f32, nu: f32) -> f32 {
    let ln_det = ln_acc(det);
    if (nu > 0.0) {
        return -0.5 * ln_det - 0.5 * (nu + 3.0) * ln_acc(1.0 + nis / nu);
    }
    return -0.5 * (3.0 * LN_2PI + ln_det + nis);
}

// The propagation's coefficients at th2 = |w dt|^2: s0 = sin(th)/th, s1 = (1 - cos th)/th^2, s2 =
// (th - sin th)/th^3 of the transition, and the quaternion step's cos(th/2), sin(th/2)/th; by their
// series where th2 <= 0.01.
struct StepCoefficients {
    s0: f32,
    s1: f32,
    s2: f32,
    cq: f32,
    sq: f32,
}

fn step_coefficients(th2: f32) -> StepCoefficients {
    var k: StepCoefficients;
    if (th2 <= 0.01) {
        let x = th2;
        k.s0 = 1.0 - x / 6.0 * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0)));
        k.s1 = 0.5 * (1.0 - x / 12.0 * (1.0 - x / 30.0 * (1.0 - x / 56.0 * (1.0 - x / 90.0))));
        k.s2 = (1.0 / 6.0) * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0 * (1.0 - x / 110.0))));
        let h = 0.25 * x;
        k.cq = 1.0 - h / 2.0 * (1.0 - h / 12.0 * (1.0 - h / 30.0 * (1.0 - h / 56.0)));
        k.sq = 0.5 * (1.0 - h / 6.0 * (1.0 - h / 20.0 * (1.0 - h / 42.0 * (1.0 - h / 72.0))));
    } else {
        let th = sqrt(th2);
        k.s0 = sin(th) / th;
        k.s1 = (1.0 - cos(th)) / th2;
        k.s2 = (th - sin(th)) / (th2 * th);
        k.cq = cos(0.5 * th);
        k.sq = sin(0.5 * th) / th;
    }
    return k;
}

// The transition's attitude blocks at rate w over dt with coefficients k: A = Phi11 = I - a [w x] +
// b [w x]^2 and B = Phi12 = b [w x] - dt I - c [w x]^2 (a = dt s0, b = dt^2 s1, c = dt^3 s2), row by row.
struct AttitudeBlocks {
    a: array<vec3<f32>, 3>,
    b: array<vec3<f32>, 3>,
}

fn attitude_blocks(w: vec3<f32>, dt: f32, k: StepCoefficients) -> AttitudeBlocks {
    let a = dt * k.s0;
    let bb = dt * dt * k.s1;
    let cc = dt * dt * dt * k.s2;
    let n2 = dot(w, w);
    var o: AttitudeBlocks;
    var W = array<vec3<f32>, 3>(vec3<f32>(0.0, -w.z, w.y), vec3<f32>(w.z, 0.0, -w.x), vec3<f32>(-w.y, w.x, 0.0));
    for (var r = 0u; r < 3u; r = r + 1u) {
        for (var c = 0u; c < 3u; c = c + 1u) {
            var id = 0.0;
            var d2 = 0.0;
            if (r == c) {
                id = 1.0;
                d2 = n2;
            }
            let w2 = w[r] * w[c] - d2;
            o.a[r][c] = id - a * W[r][c] + bb * w2;
            o.b[r][c] = bb * W[r][c] - dt * id - cc * w2;
        }
    }
    return o;
}
