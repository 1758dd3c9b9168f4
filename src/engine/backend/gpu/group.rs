//! WGSL for rings past the unrolled sizes ([`grouped`]): `shaders/ring_group.wgsl` with its
//! `{{...}}` lines expanded, one workgroup per ring, each invocation's slots of gyroscopes
//! unrolled. Its size grows with the slots per invocation (at most ⌈1024 / [`INVOCATIONS`]⌉ =
//! 8), not with N: on lavapipe N = 128 compiles in about a second, N = 1024 in about 6 s.

use std::fmt::Write;

use super::layout::Layout;
use super::wgsl::{constants, Precision};
use crate::physics::model::Coupling;
use crate::physics::observables::{PER_GYROSCOPE, WGSL};

/// The template; see its header.
pub const TEMPLATE: &str = include_str!("../../../../shaders/ring_group.wgsl");

/// The smallest ring integrated one workgroup per ring (smaller ones: one invocation per ring,
/// src/engine/backend/gpu/wgsl.rs) on a hardware GPU, where an unrolled ring keeps 9N floats per
/// invocation in registers.
pub const GROUP_FROM: usize = 33;
/// The same on a software adapter (lavapipe), where barriers are dear: the grouped N = 64
/// ran 14 times slower there than the unrolled one, which compiles in 33 s (N = 128 took two
/// minutes, so larger rings are grouped).
pub const GROUP_FROM_SOFTWARE: usize = 65;

/// Invocations per workgroup.
pub const INVOCATIONS: usize = 128;

/// Whether rings of `n` run one workgroup per ring on an adapter of type `device`.
pub fn grouped(n: usize, device: wgpu::DeviceType) -> bool {
    n >= if device == wgpu::DeviceType::Cpu { GROUP_FROM_SOFTWARE } else { GROUP_FROM }
}

/// Gyroscopes per invocation for rings of `n`.
pub fn slots(n: usize) -> usize {
    n.div_ceil(INVOCATIONS)
}

/// Shader source for rings of `n` gyroscopes (more than 16, so folded sums), with or without
/// noise, in `precision`.
pub fn generate(precision: Precision, n: usize, coupling: Coupling, noisy: bool) -> String {
    let at = Layout::new(n, noisy);
    assert!(at.folded(), "a grouped ring keeps folded sums");
    let g = slots(n);
    super::wgsl::expand(
        TEMPLATE,
        precision,
        noisy,
        |line| {
            constants(line, at, precision)
                .replace("{{G}}", &g.to_string())
                .replace("{{W}}", &INVOCATIONS.to_string())
        },
        |name| match name.strip_prefix("NOISE_") {
            Some(part) => noise_block(part, at, g),
            None => block(name, g, coupling, noisy),
        },
    )
}

/// The `{{NOISE_*}}` blocks: the OU state z_j of each slot and its forcing q_j z_j, drawn as
/// in `Noise::advance` (src/physics/model/noise.rs) and as the unrolled shader draws them; without
/// noise only zero forcings.
fn noise_block(part: &str, at: Layout, g: usize) -> String {
    let mut s = String::new();
    let w = &mut s;
    let j = |k: usize| format!("(lid * G + {k}u)");
    let each = |w: &mut String, f: &dyn Fn(usize) -> String| {
        (0..g).for_each(|k| writeln!(w, "{}", f(k)).unwrap())
    };
    let forcing = |z: &str| -> String {
        let terms: Vec<String> = (0..g).map(|k| format!("q{k} * {z}{k}")).collect();
        format!("Noise({})", terms.join(", "))
    };
    let z_at = |k: usize| format!("state[r * STATE + {}u + {}]", at.ou_state(0), j(k));
    match (part, at.noisy) {
        ("FIELDS", _) => each(w, &|k| format!("    w{k}: real,")),
        ("PARAM_VARS", true) => {
            each(w, &|k| format!("var<private> q{k}: real;"));
            writeln!(w, "var<private> ou_decay: real;\nvar<private> ou_kick: real;").unwrap();
        }
        ("PARAMS", true) => {
            each(w, &|k| {
                format!(
                    "    if {j} < N {{\n        q{k} = params[p + {}u + {j}];\n    }}",
                    at.noise_gain(0),
                    j = j(k)
                )
            });
            writeln!(
                w,
                "    ou_decay = params[p + {}u];\n    ou_kick = params[p + {}u];",
                at.ou_decay(),
                at.ou_kick()
            )
            .unwrap();
        }
        ("LOAD", true) => {
            writeln!(w, "    let key = vec2<u32>(keys[2u * r], keys[2u * r + 1u]);").unwrap();
            each(w, &|k| {
                format!(
                    "    var z{k}: real = 0.0;\n    if {} < N {{\n        z{k} = {};\n    }}",
                    j(k),
                    z_at(k)
                )
            });
        }
        ("LOAD", false) => {
            writeln!(w, "    let w0 = Noise();\n    let w1 = Noise();\n    let w2 = Noise();")
                .unwrap()
        }
        ("STEP", true) => {
            writeln!(w, "        let step = chunk.step0 + k;").unwrap();
            each(w, &|k| {
                format!(
                    "        let n{k} = normals(threefry(vec2<u32>(step, {}), key));\n        let zm{k} = ou_decay * z{k} + ou_kick * n{k}.x;\n        let ze{k} = ou_decay * zm{k} + ou_kick * n{k}.y;",
                    j(k)
                )
            });
            writeln!(
                w,
                "        let w0 = {};\n        let w1 = {};\n        let w2 = {};",
                forcing("z"),
                forcing("zm"),
                forcing("ze")
            )
            .unwrap();
        }
        ("END", true) => each(w, &|k| format!("        z{k} = ze{k};")),
        ("STORE", true) => {
            each(w, &|k| format!("    if {} < N {{\n        {} = z{k};\n    }}", j(k), z_at(k)))
        }
        (_, false) => {}
        (other, _) => {
            panic!("shaders/ring_group.wgsl: unknown template block {{{{NOISE_{other}}}}}")
        }
    }
    s
}

/// The unrolled lines of one `{{NAME}}` block: each slot g (gyroscope `j{g}` = lid G + g, which
/// exists where `j{g} < N`) or each invocation on its own line.
fn block(name: &str, g: usize, coupling: Coupling, noisy: bool) -> String {
    let mut s = String::new();
    let w = &mut s;
    // Gyroscope index and whether it exists, as WGSL expressions.
    let j = |k: usize| format!("(lid * G + {k}u)");
    let each = |w: &mut String, f: &dyn Fn(usize) -> String| {
        (0..g).for_each(|k| writeln!(w, "{}", f(k)).unwrap())
    };
    let guarded = |k: usize, body: String| format!("    if {} < N {{\n{body}\n    }}", j(k));
    let stencil = |shared: &str, k: usize| {
        // Keep in sync with the stencil of `ring_rhs` in src/physics/model/ring.rs.
        let (x, prev, next) = (
            format!("{shared}[{}]", j(k)),
            format!("{shared}[prev_of{}]", j(k)),
            format!("{shared}[next_of{}]", j(k)),
        );
        match coupling {
            Coupling::Bidirectional => format!("{next} - {x} - {x} + {prev}"),
            Coupling::Unidirectional => format!("{prev} - {x}"),
        }
    };
    match name {
        "FIELDS" => each(w, &|k| format!("    g{k}: vec4<real>,")),
        "PARAM_VARS" => {
            each(w, &|k| format!("var<private> c{k}: vec4<real>;\nvar<private> l{k}: real;"))
        }
        "PUBLISH" => each(w, &|k| guarded(k, format!("        xs[{}] = s.g{k}.x;", j(k)))),
        "PUBLISH_TANGENT" => each(w, &|k| guarded(k, format!("        vs[{}] = v.g{k}.x;", j(k)))),
        "RHS" => each(w, &|k| {
            // Keep in sync with `ay += noise[j]` in `ring_rhs`.
            let noise = if noisy { format!("\n    d.g{k}.w += w.w{k};") } else { String::new() };
            format!(
                "    d.g{k} = gyro_rhs(s.g{k}, c{k}, l{k}, drive, {});{noise}",
                stencil("xs", k)
            )
        }),
        "JVP" => each(w, &|k| {
            format!("    d.g{k} = gyro_jvp(s.g{k}, v.g{k}, c{k}, l{k}, {});", stencil("vs", k))
        }),
        "AXPY" => each(w, &|k| format!("    r.g{k} = a.g{k} + t * b.g{k};")),
        "COMBINE" => {
            each(w, &|k| {
                format!("    r.g{k} = s.g{k} + sixth * (k1.g{k} + 2.0 * (k2.g{k} + k3.g{k}) + k4.g{k});")
            })
        }
        "LOAD_PARAMS" => each(w, &|k| {
            // Slots past N keep zero coefficients (and a zero state): they stay at rest.
            guarded(
                k,
                format!(
                    "        let q = p + 4u * {j};\n        c{k} = vec4<real>(params[q], params[q + 1u], params[q + 2u], params[q + 3u]);\n        l{k} = params[p + 4u * N + {j}];",
                    j = j(k)
                ),
            )
        }),
        "LOAD_STATE" => each(w, &|k| {
            guarded(
                k,
                format!(
                    "        let q = b + {};\n        s.g{k} = vec4<real>(state[q], state[q + N], state[q + 2u * N], state[q + 3u * N]);",
                    j(k)
                ),
            )
        }),
        "STORE_STATE" => each(w, &|k| {
            guarded(
                k,
                format!(
                    "        let q = b + {};\n        state[q] = s.g{k}.x;\n        state[q + N] = s.g{k}.y;\n        state[q + 2u * N] = s.g{k}.z;\n        state[q + 3u * N] = s.g{k}.w;\n        here = here || out_of_bounds(s.g{k}.x) || out_of_bounds(s.g{k}.z);",
                    j(k)
                ),
            )
        }),
        "MAX_PARTS" => {
            (0..INVOCATIONS).for_each(|q| writeln!(w, "        m = max(m, part[{q}u]);").unwrap())
        }
        "SUM_PARTS" => {
            (0..INVOCATIONS).for_each(|q| writeln!(w, "            total += part[{q}u];").unwrap())
        }
        "OWN_SUM" => each(w, &|k| {
            format!("        if {} < N {{\n            own += s.g{k}.x;\n        }}", j(k))
        }),
        "ACC_DECL" => each(w, &|k| {
            format!(
                "    var acc{k}_0 = vec4<real>();\n    var acc{k}_1 = vec2<real>();\n    var u2_{k}: real = 0.0;"
            )
        }),
        "ACC_ADD" => each(w, &|k| {
            // The sums of PER_GYROSCOPE (src/physics/observables/sums.rs), four and two to an
            // accumulator.
            let terms: Vec<String> = (0..PER_GYROSCOPE.len())
                .map(|f| {
                    WGSL[f]
                        .replace("{x}", &format!("s.g{k}.x"))
                        .replace("{y}", &format!("s.g{k}.z"))
                })
                .collect();
            format!(
                "        acc{k}_0 += vec4<real>({});\n        acc{k}_1 += vec2<real>({});",
                terms[..4].join(", "),
                terms[4..].join(", ")
            )
        }),
        "FOLD_ADD" => each(w, &|k| {
            // Keep in sync with the fold of `Sums::add`.
            format!(
                "        if {j} < N {{\n            let u = s.g{k}.x - mean;\n            sums[fold + {j} * period] += u;\n            u2_{k} += u * u;\n        }}",
                j = j(k)
            )
        }),
        "ACC_STORE" => each(w, &|k| {
            let fields = ["x", "y", "z", "w"];
            let mut body = String::new();
            for f in 0..PER_GYROSCOPE.len() {
                let (acc, part) = if f < 4 { (0, fields[f]) } else { (1, fields[f - 4]) };
                writeln!(body, "        sums[o + {f}u * N + {}] = acc{k}_{acc}.{part};", j(k))
                    .unwrap();
            }
            write!(body, "        sums[o + U_U2 + {}] = u2_{k};", j(k)).unwrap();
            guarded(k, body)
        }),
        "PERIOD_DECL" => each(w, &|k| format!("    var start{k} = s.g{k}.xz;")),
        "PERIOD_CHECK" => each(w, &|k| {
            format!(
                "                period_diff = max(period_diff, max(abs(s.g{k}.x - start{k}.x), abs(s.g{k}.z - start{k}.y)));"
            )
        }),
        "PERIOD_SAVE" => each(w, &|k| format!("            start{k} = s.g{k}.xz;")),
        "UNIT_TANGENT" => each(w, &|k| {
            format!(
                "    v.g{k} = vec4<real>(real(c == {j}), real(c == N + {j}), real(c == 2u * N + {j}), real(c == 3u * N + {j}));",
                j = j(k)
            )
        }),
        "STORE_TANGENT" => each(w, &|k| {
            guarded(
                k,
                format!(
                    "        let q = o + {};\n        sums[q] = v.g{k}.x;\n        sums[q + N] = v.g{k}.y;\n        sums[q + 2u * N] = v.g{k}.z;\n        sums[q + 3u * N] = v.g{k}.w;",
                    j(k)
                ),
            )
        }),
        other => panic!("shaders/ring_group.wgsl: unknown template block {{{{{other}}}}}"),
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every grouped shader parses and validates with naga (f32, and f64 with FLOAT64), no
    /// adapter needed, for the sizes at the ends of the range and between.
    #[test]
    fn grouped_shaders_validate_with_naga() {
        for n in [17, GROUP_FROM, 64, 65, 100, 128, 129, 1000, 1024] {
            for (precision, caps) in [
                (Precision::F32, naga::valid::Capabilities::empty()),
                (Precision::F64, naga::valid::Capabilities::FLOAT64),
            ] {
                for (coupling, noisy) in [
                    (Coupling::Bidirectional, precision == Precision::F32),
                    (Coupling::Unidirectional, false),
                ] {
                    let src = generate(precision, n, coupling, noisy);
                    assert!(!src.lines().any(|l| l.trim().starts_with("{{")), "N = {n}");
                    let module = naga::front::wgsl::parse_str(&src)
                        .unwrap_or_else(|e| panic!("N = {n}: {}", e.emit_to_string(&src)));
                    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), caps)
                        .validate(&module)
                        .unwrap_or_else(|e| panic!("N = {n}: {}", e.emit_to_string(&src)));
                }
            }
        }
    }

    /// The source grows with the slots per invocation, not with N.
    #[test]
    fn grouped_shaders_stay_small() {
        let len = |n| generate(Precision::F32, n, Coupling::Bidirectional, false).len();
        assert_eq!(slots(128), 1);
        assert_eq!(slots(129), 2);
        assert_eq!(slots(1024), 8);
        assert!(len(128) < len(40) + 100, "{} {}", len(40), len(128));
        assert!(len(1024) < 8 * len(128), "{} {}", len(1024), len(128));
        assert!(
            grouped(33, wgpu::DeviceType::DiscreteGpu)
                && !grouped(32, wgpu::DeviceType::DiscreteGpu)
        );
        assert!(grouped(65, wgpu::DeviceType::Cpu) && !grouped(64, wgpu::DeviceType::Cpu));
    }
}
