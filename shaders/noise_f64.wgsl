// Two standard normals from two random words (Box-Muller) in f64, from polynomials: WGSL has
// no f64 log, sin or cos (and naga's are invalid SPIR-V, gfx-rs/wgpu#6087). Keep in sync with
// `normals_f64` in src/physics/model/noise.rs, which says how; within 4 ulp of the CPU's normals.

const LG1: f64 = 6.666666666666735130e-01;
const LG2: f64 = 3.999999999940941908e-01;
const LG3: f64 = 2.857142874366239149e-01;
const LG4: f64 = 2.222219843214978396e-01;
const LG5: f64 = 1.818357216161805012e-01;
const LG6: f64 = 1.531383769920937332e-01;
const LG7: f64 = 1.479819860511658591e-01;
const LN2_HI: f64 = 6.93147180369123816490e-01;
const LN2_LO: f64 = 1.90821492927058770002e-10;
const SQRT_2: f64 = 1.4142135623730951;

const S1: f64 = -1.66666666666666324348e-01;
const S2: f64 = 8.33333333332248946124e-03;
const S3: f64 = -1.98412698298579493134e-04;
const S4: f64 = 2.75573137070700676789e-06;
const S5: f64 = -2.50507602534068634195e-08;
const S6: f64 = 1.58969099521155010221e-10;
const C1: f64 = 4.16666666666666019037e-02;
const C2: f64 = -1.38888888888741095749e-03;
const C3: f64 = 2.48015872894767294178e-05;
const C4: f64 = -2.75573143513906633035e-07;
const C5: f64 = 2.08757232129817482790e-09;
const C6: f64 = -1.13596475577881948265e-11;
// π / 2^23: one step of r1 >> 8 within a quarter turn, 2π / 2^24.
const ANGLE_STEP: f64 = 3.141592653589793 / 8388608.0;

// ln(m / 2^25) for an odd m < 2^25 (fdlibm e_log.c).
fn ln_odd_over_2_25(m: u32) -> f64 {
    var e = firstLeadingBit(m);
    // m 2^-e in [1, 2), exact: 2^-e is an f32 power of two (naga has no f64 bitcast).
    var f = f64(m) * f64(bitcast<f32>((127u - e) << 23u));
    if f > SQRT_2 {
        f = f * 0.5;
        e = e + 1u;
    }
    let k = f64(e) - 25.0;
    let g = f - 1.0;
    let s = g / (2.0 + g);
    let z = s * s;
    let w = z * z;
    let t1 = w * (LG2 + w * (LG4 + w * LG6));
    let t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
    let hfsq = 0.5 * g * g;
    return k * LN2_HI - ((hfsq - (s * (hfsq + (t2 + t1)) + k * LN2_LO)) - g);
}

// cos and sin of 2π i / 2^24 for i < 2^24: the nearest quarter turn q, the rest in
// [-π/4, π/4] (fdlibm k_sin.c, k_cos.c).
fn cos_sin_quarter_turns(i: u32) -> vec2<f64> {
    let q = (i + (1u << 21u)) >> 22u;
    let x = f64(i32(i) - i32(q << 22u)) * ANGLE_STEP;
    let z = x * x;
    let sn = x + z * x * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let cs = 1.0 - (0.5 * z - z * r);
    switch q & 3u {
        case 0u: {
            return vec2<f64>(cs, sn);
        }
        case 1u: {
            return vec2<f64>(-sn, cs);
        }
        case 2u: {
            return vec2<f64>(-cs, -sn);
        }
        default: {
            return vec2<f64>(sn, -cs);
        }
    }
}

fn normals(r: vec2<u32>) -> vec2<real> {
    let radius = sqrt(-2.0 * ln_odd_over_2_25(2u * (r.x >> 8u) + 1u));
    let cs = cos_sin_quarter_turns(r.y >> 8u);
    return vec2<real>(radius * cs.x, radius * cs.y);
}
