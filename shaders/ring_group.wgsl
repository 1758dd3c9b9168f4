// The gyroscope ring on the GPU for rings past the unrolled sizes (with noise, shaders/noise.wgsl
// is appended and the noise blocks mirror those of ring.wgsl, gyroscope by gyroscope): one workgroup integrates one
// ring (one parameter point), each of its W invocations G consecutive gyroscopes (slots g =
// 0..G-1, gyroscope j = lid G + g; slots past N idle), the neighbours' drive displacements
// passed through workgroup memory at every RK4 stage, for one chunk of RK4 steps.
//
// The mirror of shaders/ring.wgsl (same buffers, same `Layout` of src/engine/backend/gpu/layout.rs,
// same arithmetic per gyroscope: `ring_rhs` in src/physics/model/ring.rs, `Rk4::step` in
// src/physics/model/rk4.rs, the folded sums of `Sums::add` in src/physics/observables/sums.rs). A template:
// src/engine/backend/gpu/group.rs expands every `{{...}}` line for one N with the slot loops
// unrolled (no per-invocation array), and the loops over invocations too (lavapipe stops an
// invocation after 65,535 loop iterations in all, so no loop runs inside the step loop).

{{COMMON}}

// Gyroscopes per invocation and invocations per workgroup.
const G: u32 = {{G}}u;
const W: u32 = {{W}}u;

// The drive displacements of the stage being evaluated (the tangent's in `vs`), for the
// neighbours; one partial per invocation (a sum or a maximum) for the ring-wide reductions.
var<workgroup> xs: array<real, N>;
var<workgroup> vs: array<real, N>;
var<workgroup> part: array<real, W>;
var<workgroup> ring_mean: real;
var<workgroup> halt: u32;
var<workgroup> bad: atomic<u32>;

// The slots of one invocation: slot g is `g{g}` = (X, X', Y, Y') of gyroscope lid G + g.
struct Ring {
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

fn prev_of(j: u32) -> u32 {
    return select(j - 1u, N - 1u, j == 0u);
}

fn next_of(j: u32) -> u32 {
    return select(j + 1u, 0u, j + 1u >= N);
}

// Every invocation's drive displacements into `xs`, between barriers (the previous stage's
// readers are done before it is overwritten).
fn publish(s: Ring) {
    workgroupBarrier();
{{PUBLISH}}
    workgroupBarrier();
}

fn publish_tangent(v: Ring) {
    workgroupBarrier();
{{PUBLISH_TANGENT}}
    workgroupBarrier();
}

fn ring_rhs(s: Ring, drive: real, w: Noise) -> Ring {
    publish(s);
    var d: Ring;
{{RHS}}
    return d;
}

// The stencil is the tangent's, so only the tangent's drive displacements are passed around.
fn ring_jvp(s: Ring, v: Ring) -> Ring {
    publish_tangent(v);
    var d: Ring;
{{JVP}}
    return d;
}

fn load_params(r: u32) {
    let p = r * PARAMS;
{{LOAD_PARAMS}}
    coriolis = params[p + P_CORIOLIS];
    ring_h = params[p + P_STEP];
{{NOISE_PARAMS}}
}

fn load_state(r: u32) -> Ring {
    let b = r * STATE;
    var s: Ring;
{{LOAD_STATE}}
    return s;
}

fn store_state(r: u32, s: Ring) {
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
    var v: Ring;
{{UNIT_TANGENT}}
    // The first chunk.steps steps of a period: a whole period (the monodromy matrix), or half
    // of one (the continuation's half-period condition).
    v = tangent_flow(s, v, chunk.steps);
    let o = (r * 4u * N + c) * 4u * N;
{{STORE_TANGENT}}
}
