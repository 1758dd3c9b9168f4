// What shaders/ring.wgsl and shaders/ring_group.wgsl share, included by both where they say
// {{COMMON}}: the float type, the constants of the ring's buffers (from `Layout` in
// src/engine/backend/gpu/layout.rs), the dispatch uniforms and bindings, one gyroscope's derivative
// and linearization, the RK4 combination, and the small helpers. Its {{...}} blocks are
// expanded by the including shader's generator, for its own `Ring` (one ring's gyroscopes, or
// one invocation's slots).

// The float type of the ring's arithmetic and buffers: f32, or f64 where the adapter has
// SHADER_F64 (`--precision f64`); one template for both.
alias real = {{REAL}};

const N: u32 = {{N}}u;
// Floats per ring in `params`: c_j (4N), l_j (N), coriolis, the step h, then with noise q_j
// (N), the OU half-step decay and kick; padding.
const PARAMS: u32 = {{PARAMS}}u;
// Floats per ring in `state`: 4N, the divergence flag (0: running, else the period it was
// found at), then with noise z_j (N).
const STATE: u32 = {{STATE}}u;
// Floats per ring and chunk in `sums`, laid out as `Sums`: x, x2, x_sin, x_cos, y_sin, y_cos
// (N each); then for N <= PAIRWISE_MAX diff2 for every pair j < k and period_diff, for a
// larger ring period_diff, u2 (N: the sums of U_j^2, U_j = X_j minus the ring's mean) and the
// fold (the sums of U_j at each step s of the period, N steps_per_period, at U_FOLD + j P + s):
// SUMS_FIXED floats and FOLD_N per step of the period (see `sums_len`).
const SUMS_FIXED: u32 = {{SUMS_FIXED}}u;
const FOLD_N: u32 = {{FOLD_N}}u;
// Offsets into a ring's slices, from `Layout` in src/engine/backend/gpu/layout.rs (which also gives
// the unrolled per-gyroscope indices below): the Coriolis factor and the step h in `params`,
// the divergence flag in `state`, period_diff in `sums`.
const P_CORIOLIS: u32 = {{P_CORIOLIS}}u;
const P_STEP: u32 = {{P_STEP}}u;
const S_FLAG: u32 = {{S_FLAG}}u;
const U_PERIOD: u32 = {{U_PERIOD}}u;
// Folded rings only: the start of u2 and of the fold in `sums`.
const U_U2: u32 = {{U_U2}}u;
const U_FOLD: u32 = {{U_FOLD}}u;
// `Chunk::resid` of a chunk that writes no residuals.
const NO_RESIDUAL: u32 = 0xffffffffu;

// Keep in sync with `Chunk` in src/engine/backend/gpu/mod.rs.
struct Chunk {
    rings: u32,
    steps: u32,
    // Step index modulo steps_per_period at the start of the chunk.
    phase0: u32,
    steps_per_period: u32,
    // |X|, |Y| beyond which a ring is frozen as diverged.
    bound: f32,
    // Where the measuring entry point writes this chunk's partial sums.
    slot: u32,
    // Global step index at the start of the chunk (the noise counter).
    step0: u32,
    // Where the transient entry point writes each ring's largest residual of this chunk
    // (`sums[resid + r]`), or NO_RESIDUAL.
    resid: u32,
}

@group(0) @binding(0) var<uniform> chunk: Chunk;
@group(0) @binding(1) var<storage, read> params: array<real>;
@group(0) @binding(2) var<storage, read_write> state: array<real>;
// sin(π i / P) for i = 0..2P (2P + 1 entries, the last one wraps), then cos(2π k / P), k < P.
@group(0) @binding(3) var<storage, read> drive: array<real>;
@group(0) @binding(4) var<storage, read_write> sums: array<real>;
// The noise key of each ring (two words), with noise only.
@group(0) @binding(5) var<storage, read> keys: array<u32>;

// One gyroscope's derivative; `stencil` is the coupling term without λ.
fn gyro_rhs(s: vec4<real>, c: vec4<real>, l: real, drive: real, stencil: real) -> vec4<real> {
    let x = s.x;
    let vx = s.y;
    let y = s.z;
    let vy = s.w;
    let ax = c.w * drive - c.x * vx - c.y * x - c.z * x * x * x + coriolis * vy + l * stencil;
    let ay = -c.x * vy - c.y * y - c.z * y * y * y - coriolis * vx;
    return vec4<real>(vx, ax, vy, ay);
}

// One gyroscope's linearized derivative along the tangent `v`; `stencil` is the coupling of
// the tangent. Keep in sync with `ring_jvp` in src/physics/model/ring.rs.
fn gyro_jvp(s: vec4<real>, v: vec4<real>, c: vec4<real>, l: real, stencil: real) -> vec4<real> {
    let dax = -c.x * v.y - c.y * v.x - 3.0 * c.z * s.x * s.x * v.x + coriolis * v.w + l * stencil;
    let day = -c.x * v.w - c.y * v.z - 3.0 * c.z * s.z * s.z * v.z - coriolis * v.y;
    return vec4<real>(v.y, dax, v.w, day);
}

// a + t b
fn axpy(a: Ring, t: real, b: Ring) -> Ring {
    var r: Ring;
{{AXPY}}
    return r;
}

// s + sixth (k1 + 2 (k2 + k3) + k4)
fn rk4_combine(s: Ring, sixth: real, k1: Ring, k2: Ring, k3: Ring, k4: Ring) -> Ring {
    var r: Ring;
{{COMBINE}}
    return r;
}

fn rk4_step(s: Ring, h: real, d0: real, d1: real, d2: real, w0: Noise, w1: Noise, w2: Noise) -> Ring {
    let k1 = ring_rhs(s, d0, w0);
    let k2 = ring_rhs(axpy(s, 0.5 * h, k1), d1, w1);
    let k3 = ring_rhs(axpy(s, 0.5 * h, k2), d1, w1);
    let k4 = ring_rhs(axpy(s, h, k3), d2, w2);
    return rk4_combine(s, h / 6.0, k1, k2, k3, k4);
}

// Inf or NaN, tested on the bits of the exponent (a compiler may assume comparisons never see
// NaN).
fn not_finite(v: real) -> bool {
{{NOT_FINITE}}
}

fn out_of_bounds(v: real) -> bool {
    return not_finite(v) || abs(v) > real(chunk.bound);
}

// Floats per ring and chunk in `sums`.
fn sums_len() -> u32 {
    return SUMS_FIXED + FOLD_N * chunk.steps_per_period;
}

fn next_phase(i: u32, period: u32) -> u32 {
    return select(i + 1u, 0u, i + 1u == period);
}


// The tangent `v0` carried along the orbit from `s0` over `steps` RK4 steps from a period
// start: the orbit and its linearization stepped together. Mirrors `flow_map` in
// src/physics/floquet.rs.
fn tangent_flow(s0: Ring, v0: Ring, steps: u32) -> Ring {
    var s = s0;
    var v = v0;
    let h = ring_h;
    for (var i = 0u; i < steps; i++) {
        let d0 = drive[2u * i];
        let d1 = drive[2u * i + 1u];
        let d2 = drive[2u * i + 2u];
        let k1 = ring_rhs(s, d0, Noise());
        let t1 = ring_jvp(s, v);
        let s2 = axpy(s, 0.5 * h, k1);
        let v2 = axpy(v, 0.5 * h, t1);
        let k2 = ring_rhs(s2, d1, Noise());
        let t2 = ring_jvp(s2, v2);
        let s3 = axpy(s, 0.5 * h, k2);
        let v3 = axpy(v, 0.5 * h, t2);
        let k3 = ring_rhs(s3, d1, Noise());
        let t3 = ring_jvp(s3, v3);
        let s4 = axpy(s, h, k3);
        let v4 = axpy(v, h, t3);
        let k4 = ring_rhs(s4, d2, Noise());
        let t4 = ring_jvp(s4, v4);
        s = rk4_combine(s, h / 6.0, k1, k2, k3, k4);
        v = rk4_combine(v, h / 6.0, t1, t2, t3, t4);
    }
    return v;
}
