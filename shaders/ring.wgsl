// The gyroscope ring on the GPU: one invocation integrates one ring (one parameter point) for
// one chunk of RK4 steps, its state kept in `state` between chunks.
//
// Keep in sync with src/physics/model/ring.rs (`ring_rhs`), src/physics/model/rk4.rs (`Rk4::step`) and
// src/physics/observables.rs (`Sums::add`), and the noise blocks with `Noise::advance` in
// src/physics/model/noise.rs (shaders/noise.wgsl is appended when the ring has noise). This file is a
// template: src/engine/backend/gpu/wgsl.rs expands
// every `{{...}}` line for one ring size N with the gyroscope loops unrolled (on lavapipe,
// per-invocation arrays indexed in loops ran 45x slower than unrolled code). Variable names
// follow the Rust: gyroscope j is `g{j}` = (X, X', Y, Y'), its coefficients `c{j}` =
// (damping γ, stiffness k, cubic β, force f) and `l{j}` (coupling λ), all dimensionless.

{{COMMON}}

struct Ring {
{{RING_FIELDS}}
}

// The sense-axis forcing q_j z_j of every gyroscope at one time (all zero without noise).
struct Noise {
{{NOISE_FIELDS}}
}

{{PARAM_VARS}}
var<private> coriolis: real;
var<private> ring_h: real;

fn ring_rhs(s: Ring, drive: real, w: Noise) -> Ring {
    var d: Ring;
{{RHS}}
    return d;
}

fn ring_jvp(s: Ring, v: Ring) -> Ring {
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
{{STORE_STATE}}
    var bad = false;
{{CHECK_STATE}}
    // The flag records the drive periods integrated by the end of this chunk (at least 1).
    if bad {
        state[b + S_FLAG] = real((chunk.step0 + chunk.steps + chunk.steps_per_period - 1u) / chunk.steps_per_period);
    }
}

@compute @workgroup_size(64)
fn transient(@builtin(global_invocation_id) id: vec3<u32>) {
    let r = id.x;
    if r >= chunk.rings || state[r * STATE + S_FLAG] != 0.0 {
        return;
    }
    load_params(r);
    var s = load_state(r);
    let steps = chunk.steps;
    let period = chunk.steps_per_period;
    let h = ring_h;
    var i = chunk.phase0;
    // The largest residual of a period (the change of every X, Y over it) in this chunk, for
    // the settle check (keep in sync with `crate::integrate::residual`).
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
    if chunk.resid != NO_RESIDUAL {
        sums[chunk.resid + r] = period_diff;
    }
}

// Like `transient`, adding every sample (before each step) to this chunk's partial sums (a
// folded ring's fold in place: the host zeroes it before the batch).
@compute @workgroup_size(64)
fn measure(@builtin(global_invocation_id) id: vec3<u32>) {
    let r = id.x;
    if r >= chunk.rings || state[r * STATE + S_FLAG] != 0.0 {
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
    // The X, Y of the last period start in this chunk, to compare one period later
    // (keep in sync with `Sums::add_period`).
    var period_diff: real = 0.0;
    var have_start = i == 0u;
{{PERIOD_DECL}}
{{NOISE_LOAD}}
    for (var k = 0u; k < steps; k++) {
        let sn = drive[2u * i];
        let cs = drive[cos0 + i];
{{ACC_ADD}}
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
    sums[o + U_PERIOD] = period_diff;
}

// One column of the monodromy matrix: invocation (r, c) integrates ring r's orbit over the first
// chunk.steps steps of a drive period (one whole period for the monodromy) from its stored state
// (a period start) together with the tangent that starts as the unit vector e_c, and writes the
// tangent's end into `sums` (4N floats at (r 4N + c) 4N). Keep in sync with `flow_map` in
// src/physics/floquet.rs.
@compute @workgroup_size(64)
fn variational(@builtin(global_invocation_id) id: vec3<u32>) {
    let r = id.x / (4u * N);
    let c = id.x % (4u * N);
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
