// The gyroscope ring on the GPU for rings past the unrolled sizes (with noise, shaders/noise.wgsl
// is appended and the noise blocks mirror those of ring.wgsl, gyroscope by gyroscope): one workgroup integrates one
// ring (one parameter point), each of its W invocations G consecutive gyroscopes (slots g =
// 0..G-1, gyroscope j = lid G + g; slots past N idle), the neighbours' drive displacements
// passed through workgroup memory at every RK4 stage, for one chunk of RK4 steps.
//
// The mirror of shaders/ring.wgsl (same buffers, same `Layout` of src/backend/gpu/layout.rs,
// same arithmetic per gyroscope: `ring_rhs` in src/model/ring.rs, `Rk4::step` in
// src/model/rk4.rs, the folded sums of `Sums::add` in src/observables/sums.rs). A template:
// src/backend/gpu/group.rs expands every `{{...}}` line for one N with the slot loops
// unrolled (no per-invocation array), and the loops over invocations too (lavapipe stops an
// invocation after 65,535 loop iterations in all, so no loop runs inside the step loop).

alias real = {{REAL}};

const N: u32 = {{N}}u;
// Gyroscopes per invocation and invocations per workgroup.
const G: u32 = {{G}}u;
const W: u32 = {{W}}u;
const PARAMS: u32 = {{PARAMS}}u;
const STATE: u32 = {{STATE}}u;
const SUMS_FIXED: u32 = {{SUMS_FIXED}}u;
const FOLD_N: u32 = {{FOLD_N}}u;
const P_CORIOLIS: u32 = {{P_CORIOLIS}}u;
const P_STEP: u32 = {{P_STEP}}u;
const S_FLAG: u32 = {{S_FLAG}}u;
const U_PERIOD: u32 = {{U_PERIOD}}u;
const U_U2: u32 = {{U_U2}}u;
const U_FOLD: u32 = {{U_FOLD}}u;
const NO_RESIDUAL: u32 = 0xffffffffu;

// Keep in sync with `Chunk` in src/backend/gpu/layout.rs.
struct Chunk {
    rings: u32,
    steps: u32,
    phase0: u32,
    steps_per_period: u32,
    bound: f32,
    slot: u32,
    step0: u32,
    resid: u32,
}

@group(0) @binding(0) var<uniform> chunk: Chunk;
@group(0) @binding(1) var<storage, read> params: array<real>;
@group(0) @binding(2) var<storage, read_write> state: array<real>;
@group(0) @binding(3) var<storage, read> drive: array<real>;
@group(0) @binding(4) var<storage, read_write> sums: array<real>;
@group(0) @binding(5) var<storage, read> keys: array<u32>;

// The drive displacements of the stage being evaluated (the tangent's in `vs`), for the
// neighbours; one partial per invocation (a sum or a maximum) for the ring-wide reductions.
var<workgroup> xs: array<real, N>;
var<workgroup> vs: array<real, N>;
var<workgroup> part: array<real, W>;
var<workgroup> ring_mean: real;
var<workgroup> halt: u32;
var<workgroup> bad: atomic<u32>;

// The slots of one invocation: slot g is `g{g}` = (X, X', Y, Y') of gyroscope lid G + g.
struct Local {
{{FIELDS}}
}

// The sense-axis forcing q_j z_j of every slot at one time (all zero without noise).
struct Noise {
{{NOISE_FIELDS}}
}

{{PARAM_VARS}}
{{NOISE_PARAM_VARS}}
var<private> coriolis: real;
var<private> ring_h: real;
var<private> lid: u32;

fn gyro_rhs(s: vec4<real>, c: vec4<real>, l: real, drive: real, stencil: real) -> vec4<real> {
    let x = s.x;
    let vx = s.y;
    let y = s.z;
    let vy = s.w;
    let ax = c.w * drive - c.x * vx - c.y * x - c.z * x * x * x + coriolis * vy + l * stencil;
    let ay = -c.x * vy - c.y * y - c.z * y * y * y - coriolis * vx;
    return vec4<real>(vx, ax, vy, ay);
}

fn gyro_jvp(s: vec4<real>, v: vec4<real>, c: vec4<real>, l: real, stencil: real) -> vec4<real> {
    let dax = -c.x * v.y - c.y * v.x - 3.0 * c.z * s.x * s.x * v.x + coriolis * v.w + l * stencil;
    let day = -c.x * v.w - c.y * v.z - 3.0 * c.z * s.z * s.z * v.z - coriolis * v.y;
    return vec4<real>(v.y, dax, v.w, day);
}

fn prev_of(j: u32) -> u32 {
    return select(j - 1u, N - 1u, j == 0u);
}

fn next_of(j: u32) -> u32 {
    return select(j + 1u, 0u, j + 1u >= N);
}

// Every invocation's drive displacements into `xs`, between barriers (the previous stage's
// readers are done before it is overwritten).
fn publish(s: Local) {
    workgroupBarrier();
{{PUBLISH}}
    workgroupBarrier();
}

fn publish_tangent(v: Local) {
    workgroupBarrier();
{{PUBLISH_TANGENT}}
    workgroupBarrier();
}

fn ring_rhs(s: Local, drive: real, w: Noise) -> Local {
    publish(s);
    var d: Local;
{{RHS}}
    return d;
}

// The stencil is the tangent's, so only the tangent's drive displacements are passed around.
fn ring_jvp(s: Local, v: Local) -> Local {
    publish_tangent(v);
    var d: Local;
{{JVP}}
    return d;
}

fn axpy(a: Local, t: real, b: Local) -> Local {
    var r: Local;
{{AXPY}}
    return r;
}

fn rk4_combine(s: Local, sixth: real, k1: Local, k2: Local, k3: Local, k4: Local) -> Local {
    var r: Local;
{{COMBINE}}
    return r;
}

fn rk4_step(s: Local, h: real, d0: real, d1: real, d2: real, w0: Noise, w1: Noise, w2: Noise) -> Local {
    let k1 = ring_rhs(s, d0, w0);
    let k2 = ring_rhs(axpy(s, 0.5 * h, k1), d1, w1);
    let k3 = ring_rhs(axpy(s, 0.5 * h, k2), d1, w1);
    let k4 = ring_rhs(axpy(s, h, k3), d2, w2);
    return rk4_combine(s, h / 6.0, k1, k2, k3, k4);
}

fn load_params(r: u32) {
    let p = r * PARAMS;
{{LOAD_PARAMS}}
    coriolis = params[p + P_CORIOLIS];
    ring_h = params[p + P_STEP];
{{NOISE_PARAMS}}
}

fn load_state(r: u32) -> Local {
    let b = r * STATE;
    var s: Local;
{{LOAD_STATE}}
    return s;
}

fn not_finite(v: real) -> bool {
{{NOT_FINITE}}
}

fn out_of_bounds(v: real) -> bool {
    return not_finite(v) || abs(v) > real(chunk.bound);
}

fn store_state(r: u32, s: Local) {
    let b = r * STATE;
    var here = false;
{{STORE_STATE}}
    if here {
        atomicOr(&bad, 1u);
    }
    workgroupBarrier();
    // The flag records the drive periods integrated by the end of this chunk (at least 1).
    if lid == 0u && atomicLoad(&bad) != 0u {
        state[b + S_FLAG] = real((chunk.step0 + chunk.steps + chunk.steps_per_period - 1u) / chunk.steps_per_period);
    }
}

// The largest of every invocation's `v` (invocation 0 gets it; the others get their own).
fn ring_max(v: real) -> real {
    workgroupBarrier();
    part[lid] = v;
    workgroupBarrier();
    var m: real = 0.0;
    if lid == 0u {
{{MAX_PARTS}}
    }
    return m;
}

// Whether ring r takes no more steps (past the batch, or frozen as diverged): the same for
// the whole workgroup.
fn stopped(r: u32) -> bool {
    if lid == 0u {
        halt = u32(r >= chunk.rings || state[min(r, chunk.rings - 1u) * STATE + S_FLAG] != 0.0);
        atomicStore(&bad, 0u);
    }
    return workgroupUniformLoad(&halt) != 0u;
}

fn next_phase(i: u32, period: u32) -> u32 {
    return select(i + 1u, 0u, i + 1u == period);
}

fn sums_len() -> u32 {
    return SUMS_FIXED + FOLD_N * chunk.steps_per_period;
}

@compute @workgroup_size({{W}})
fn transient(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    lid = li;
    let r = wid.x;
    if stopped(r) {
        return;
    }
    load_params(r);
    var s = load_state(r);
    let steps = chunk.steps;
    let period = chunk.steps_per_period;
    let h = ring_h;
    var i = chunk.phase0;
    var period_diff: real = 0.0;
    var have_start = i == 0u;
{{PERIOD_DECL}}
{{NOISE_LOAD}}
    for (var k = 0u; k < steps; k++) {
{{NOISE_STEP}}
        s = rk4_step(s, h, drive[2u * i], drive[2u * i + 1u], drive[2u * i + 2u], w0, w1, w2);
{{NOISE_END}}
        i = next_phase(i, period);
        if i == 0u {
            if have_start {
{{PERIOD_CHECK}}
            }
{{PERIOD_SAVE}}
            have_start = true;
        }
    }
    store_state(r, s);
{{NOISE_STORE}}
    let worst = ring_max(period_diff);
    if chunk.resid != NO_RESIDUAL && lid == 0u {
        sums[chunk.resid + r] = worst;
    }
}

@compute @workgroup_size({{W}})
fn measure(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    lid = li;
    let r = wid.x;
    if stopped(r) {
        return;
    }
    load_params(r);
    var s = load_state(r);
    let o = (chunk.slot * chunk.rings + r) * sums_len();
{{ACC_DECL}}
    let steps = chunk.steps;
    let period = chunk.steps_per_period;
    let h = ring_h;
    var i = chunk.phase0;
    let cos0 = 2u * period + 1u;
    var period_diff: real = 0.0;
    var have_start = i == 0u;
{{PERIOD_DECL}}
{{NOISE_LOAD}}
    for (var k = 0u; k < steps; k++) {
        let sn = drive[2u * i];
        let cs = drive[cos0 + i];
{{ACC_ADD}}
        // The ring's mean drive displacement: each invocation's sum in the order of its
        // slots, then those in the order of the invocations.
        var own: real = 0.0;
{{OWN_SUM}}
        workgroupBarrier();
        part[lid] = own;
        workgroupBarrier();
        if lid == 0u {
            var total: real = 0.0;
{{SUM_PARTS}}
            ring_mean = total / real(N);
        }
        workgroupBarrier();
        let mean = ring_mean;
        let fold = o + U_FOLD + i;
{{FOLD_ADD}}
{{NOISE_STEP}}
        s = rk4_step(s, h, sn, drive[2u * i + 1u], drive[2u * i + 2u], w0, w1, w2);
{{NOISE_END}}
        i = next_phase(i, period);
        if i == 0u {
            if have_start {
{{PERIOD_CHECK}}
            }
{{PERIOD_SAVE}}
            have_start = true;
        }
    }
    store_state(r, s);
{{NOISE_STORE}}
{{ACC_STORE}}
    let worst = ring_max(period_diff);
    if lid == 0u {
        sums[o + U_PERIOD] = worst;
    }
}

// One column of the monodromy matrix: workgroup r 4N + c integrates ring r's orbit over the
// first chunk.steps steps of a period from its stored state together with the tangent that
// starts as the unit vector e_c, and writes the tangent's end into `sums` (4N floats at
// (r 4N + c) 4N). Keep in sync with `variational` in shaders/ring.wgsl.
@compute @workgroup_size({{W}})
fn variational(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    lid = li;
    let r = wid.x / (4u * N);
    let c = wid.x % (4u * N);
    if r >= chunk.rings {
        return;
    }
    load_params(r);
    var s = load_state(r);
    var v: Local;
{{UNIT_TANGENT}}
    let h = ring_h;
    let steps = chunk.steps;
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
    let o = (r * 4u * N + c) * 4u * N;
{{STORE_TANGENT}}
}
