//! WGSL for one ring size N: `shaders/ring.wgsl` with its `{{...}}` lines expanded, the
//! gyroscope loops unrolled.

use std::fmt::Write;

use super::layout::Layout;
use crate::physics::model::Coupling;
use crate::physics::observables::{PER_GYROSCOPE, WGSL};

/// The template; see its header.
pub const TEMPLATE: &str = include_str!("../../../../shaders/ring.wgsl");
/// The random numbers of the noise, appended to the template for a noisy ring.
pub const NOISE: &str = include_str!("../../../../shaders/noise.wgsl");
/// The Box–Muller `normals` of f32 shaders (f32 `log`, `sin`, `cos`).
pub const NOISE_F32: &str = include_str!("../../../../shaders/noise_f32.wgsl");
/// The Box–Muller `normals` of f64 shaders (polynomials, `model::noise::normals_f64`).
pub const NOISE_F64: &str = include_str!("../../../../shaders/noise_f64.wgsl");
/// What this template and the grouped one (src/engine/backend/gpu/group.rs) share, where a template
/// has the line `{{COMMON}}`.
pub const COMMON: &str = include_str!("../../../../shaders/ring_common.wgsl");

/// `template` with its `{{COMMON}}` line replaced by [`COMMON`].
pub(super) fn with_common(template: &str) -> String {
    template.replacen("\n{{COMMON}}\n", &format!("\n{COMMON}\n"), 1)
}

/// `line` with the inline `{{...}}` constants of a ring's layout (and the float type) filled
/// in.
pub(super) fn constants(line: &str, at: Layout, precision: Precision) -> String {
    let n = at.n;
    line.replace("{{REAL}}", precision.name())
        .replace("{{N}}", &n.to_string())
        .replace("{{PARAMS}}", &at.params_len().to_string())
        .replace("{{STATE}}", &at.state_len().to_string())
        .replace("{{SUMS_FIXED}}", &at.sums_fixed().to_string())
        .replace("{{FOLD_N}}", &(if at.folded() { n } else { 0 }).to_string())
        .replace("{{U_U2}}", &at.u2(0).to_string())
        .replace("{{U_FOLD}}", &at.fold(0, 0, 0).to_string())
        .replace("{{P_CORIOLIS}}", &at.coriolis().to_string())
        .replace("{{P_STEP}}", &at.step().to_string())
        .replace("{{S_FLAG}}", &at.diverged_flag().to_string())
        .replace("{{U_PERIOD}}", &at.period_diff().to_string())
}

/// The per-gyroscope running sums in groups of at most four, one accumulator each.
fn acc_groups() -> impl Iterator<Item = std::ops::Range<usize>> {
    let k = PER_GYROSCOPE.len();
    (0..k.div_ceil(4)).map(move |g| 4 * g..(4 * g + 4).min(k))
}

/// The WGSL type of an accumulator of `width` sums.
fn vector(width: usize) -> &'static str {
    ["real", "vec2<real>", "vec3<real>", "vec4<real>"][width - 1]
}

/// The pairs j < k of a ring that keeps pair sums, in the order of `Sums::diff2`; none for a
/// folded ring.
fn pairs(n: usize) -> Vec<(usize, usize)> {
    if n > crate::physics::observables::PAIRWISE_MAX {
        return Vec::new();
    }
    crate::physics::observables::pairs(n).collect()
}

/// The float type of a shader's ring arithmetic and buffers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Precision {
    F32,
    /// Needs wgpu's `SHADER_F64`.
    F64,
}

impl Precision {
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }

    /// Bytes of one float.
    pub fn bytes(self) -> usize {
        match self {
            Precision::F32 => 4,
            Precision::F64 => 8,
        }
    }

    /// The body of `not_finite(v)`.
    pub(super) fn not_finite(self) -> &'static str {
        match self {
            Precision::F32 => "    return (bitcast<u32>(v) & 0x7f800000u) == 0x7f800000u;\n",
            // naga takes no bitcast of an f64; NaN fails every comparison, so it is not <= the
            // largest finite f64, nor is an infinity.
            Precision::F64 => "    return !(abs(v) <= 1.7976931348623157e308);\n",
        }
    }
}

/// Shader source for rings of `n` gyroscopes coupled by `coupling`, with or without noise, in
/// f32.
pub fn generate(n: usize, coupling: Coupling, noisy: bool) -> String {
    generate_in(Precision::F32, n, coupling, noisy)
}

/// [`generate`] in `precision`: the same template with `real` the chosen type, and the noise's
/// Box–Muller in that type (noise_f32.wgsl or noise_f64.wgsl).
pub fn generate_in(precision: Precision, n: usize, coupling: Coupling, noisy: bool) -> String {
    let at = Layout::new(n, noisy);
    expand(
        TEMPLATE,
        precision,
        noisy,
        |line| constants(line, at, precision),
        |name| match name.strip_prefix("NOISE_") {
            Some(part) => noise_block(part, n, noisy),
            None => block(name, n, coupling, noisy),
        },
    )
}

/// A template with [`COMMON`] included, `inline` applied to every line that is not a
/// `{{NAME}}` block, every block replaced by `block(NAME)` (`NOT_FINITE` by the precision's
/// test), and the noise functions appended for a noisy ring.
pub(super) fn expand(
    template: &str,
    precision: Precision,
    noisy: bool,
    inline: impl Fn(&str) -> String,
    block: impl Fn(&str) -> String,
) -> String {
    let mut out =
        String::with_capacity(2 * template.len() + COMMON.len() + NOISE.len() + NOISE_F64.len());
    for line in with_common(template).lines() {
        let key = line.trim();
        if !(key.starts_with("{{") && key.ends_with("}}")) || key.len() < 5 {
            writeln!(out, "{}", inline(line)).unwrap();
            continue;
        }
        match &key[2..key.len() - 2] {
            "NOT_FINITE" => out.push_str(precision.not_finite()),
            name => out.push_str(&block(name)),
        }
    }
    if noisy {
        out.push_str(NOISE);
        out.push_str(match precision {
            Precision::F32 => NOISE_F32,
            Precision::F64 => NOISE_F64,
        });
    }
    out
}

/// The `{{NOISE_*}}` blocks: the OU state z_j and its forcing q_j z_j, drawn as in
/// `Noise::advance` (src/physics/model/noise.rs); without noise only zero forcings.
fn noise_block(part: &str, n: usize, noisy: bool) -> String {
    let mut s = String::new();
    let w = &mut s;
    let each = |w: &mut String, f: &dyn Fn(usize) -> String| {
        (0..n).for_each(|j| writeln!(w, "{}", f(j)).unwrap())
    };
    let forcing = |z: &str| -> String {
        let terms: Vec<String> = (0..n).map(|j| format!("q{j} * {z}{j}")).collect();
        format!("Noise({})", terms.join(", "))
    };
    let at = Layout::new(n, noisy);
    let z_at = |j: usize| format!("state[r * STATE + {}u]", at.ou_state(j));
    match (part, noisy) {
        ("FIELDS", _) => each(w, &|j| format!("    w{j}: real,")),
        ("PARAMS", true) => {
            each(w, &|j| format!("    q{j} = params[p + {}u];", at.noise_gain(j)));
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
            each(w, &|j| format!("    var z{j} = {};", z_at(j)));
        }
        ("LOAD", false) => {
            writeln!(w, "    let w0 = Noise();\n    let w1 = Noise();\n    let w2 = Noise();")
                .unwrap()
        }
        ("STEP", true) => {
            writeln!(w, "        let step = chunk.step0 + k;").unwrap();
            each(w, &|j| {
                format!(
                    "        let n{j} = normals(threefry(vec2<u32>(step, {j}u), key));\n        let zm{j} = ou_decay * z{j} + ou_kick * n{j}.x;\n        let ze{j} = ou_decay * zm{j} + ou_kick * n{j}.y;"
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
        ("END", true) => each(w, &|j| format!("        z{j} = ze{j};")),
        ("STORE", true) => each(w, &|j| format!("    {} = z{j};", z_at(j))),
        (_, false) => {}
        (other, _) => panic!("shaders/ring.wgsl: unknown template block {{{{NOISE_{other}}}}}"),
    }
    s
}

/// The unrolled lines of one `{{NAME}}` block, each gyroscope j (or pair) on its own line.
fn block(name: &str, n: usize, coupling: Coupling, noisy: bool) -> String {
    let at = Layout::new(n, noisy);
    let mut s = String::new();
    let w = &mut s;
    let prev = |j: usize| (j + n - 1) % n;
    let next = |j: usize| (j + 1) % n;
    match name {
        "RING_FIELDS" => (0..n).for_each(|j| writeln!(w, "    g{j}: vec4<real>,").unwrap()),
        "PARAM_VARS" => {
            (0..n).for_each(|j| {
                writeln!(w, "var<private> c{j}: vec4<real>;\nvar<private> l{j}: real;").unwrap()
            });
            if noisy {
                (0..n).for_each(|j| writeln!(w, "var<private> q{j}: real;").unwrap());
                writeln!(w, "var<private> ou_decay: real;\nvar<private> ou_kick: real;").unwrap();
            }
        }
        "RHS" => (0..n).for_each(|j| {
            // Keep in sync with the stencil of `ring_rhs` in src/physics/model/ring.rs.
            let stencil = match coupling {
                Coupling::Bidirectional => {
                    format!("s.g{}.x - s.g{j}.x - s.g{j}.x + s.g{}.x", next(j), prev(j))
                }
                Coupling::Unidirectional => format!("s.g{}.x - s.g{j}.x", prev(j)),
            };
            writeln!(w, "    d.g{j} = gyro_rhs(s.g{j}, c{j}, l{j}, drive, {stencil});").unwrap();
            if noisy {
                // Keep in sync with `ay += noise[j]` in `ring_rhs`.
                writeln!(w, "    d.g{j}.w += w.w{j};").unwrap();
            }
        }),
        "JVP" => (0..n).for_each(|j| {
            // Keep in sync with the stencil of `ring_jvp` in src/physics/model/ring.rs.
            let stencil = match coupling {
                Coupling::Bidirectional => {
                    format!("v.g{}.x - v.g{j}.x - v.g{j}.x + v.g{}.x", next(j), prev(j))
                }
                Coupling::Unidirectional => format!("v.g{}.x - v.g{j}.x", prev(j)),
            };
            writeln!(w, "    d.g{j} = gyro_jvp(s.g{j}, v.g{j}, c{j}, l{j}, {stencil});").unwrap()
        }),
        "UNIT_TANGENT" => (0..n).for_each(|j| {
            writeln!(
                w,
                "    v.g{j} = vec4<real>(real(c == {j}u), real(c == {}u), real(c == {}u), real(c == {}u));",
                n + j,
                2 * n + j,
                3 * n + j
            )
            .unwrap()
        }),
        "STORE_TANGENT" => (0..n).for_each(|j| {
            writeln!(
                w,
                "    sums[o + {j}u] = v.g{j}.x;\n    sums[o + {}u] = v.g{j}.y;\n    sums[o + {}u] = v.g{j}.z;\n    sums[o + {}u] = v.g{j}.w;",
                n + j,
                2 * n + j,
                3 * n + j
            )
            .unwrap()
        }),
        "AXPY" => (0..n).for_each(|j| writeln!(w, "    r.g{j} = a.g{j} + t * b.g{j};").unwrap()),
        "COMBINE" => (0..n).for_each(|j| {
            writeln!(
                w,
                "    r.g{j} = s.g{j} + sixth * (k1.g{j} + 2.0 * (k2.g{j} + k3.g{j}) + k4.g{j});"
            )
            .unwrap()
        }),
        "LOAD_PARAMS" => (0..n).for_each(|j| {
            let c = at.coefficients(j);
            writeln!(
                w,
                "    c{j} = vec4<real>(params[p + {c}u], params[p + {}u], params[p + {}u], params[p + {}u]);\n    l{j} = params[p + {}u];",
                c + 1,
                c + 2,
                c + 3,
                at.lambda(j)
            )
            .unwrap()
        }),
        "LOAD_STATE" => (0..n).for_each(|j| {
            writeln!(
                w,
                "    s.g{j} = vec4<real>(state[b + {j}u], state[b + {}u], state[b + {}u], state[b + {}u]);",
                n + j,
                2 * n + j,
                3 * n + j
            )
            .unwrap()
        }),
        "STORE_STATE" => (0..n).for_each(|j| {
            writeln!(
                w,
                "    state[b + {j}u] = s.g{j}.x;\n    state[b + {}u] = s.g{j}.y;\n    state[b + {}u] = s.g{j}.z;\n    state[b + {}u] = s.g{j}.w;",
                n + j,
                2 * n + j,
                3 * n + j
            )
            .unwrap()
        }),
        "CHECK_STATE" => (0..n).for_each(|j| {
            writeln!(w, "    bad = bad || out_of_bounds(s.g{j}.x) || out_of_bounds(s.g{j}.z);")
                .unwrap()
        }),
        "ACC_DECL" => {
            (0..n).for_each(|j| {
                for (g, group) in acc_groups().enumerate() {
                    writeln!(w, "    var acc{j}_{g} = {}();", vector(group.len())).unwrap();
                }
            });
            if at.folded() {
                (0..n).for_each(|j| writeln!(w, "    var u2_{j}: real = 0.0;").unwrap());
            }
            for (j, k) in pairs(n) {
                writeln!(w, "    var d{j}_{k}: real = 0.0;").unwrap();
            }
        }
        "ACC_ADD" => {
            // The sums of PER_GYROSCOPE (src/physics/observables/sums.rs), four to an accumulator.
            (0..n).for_each(|j| {
                for (g, group) in acc_groups().enumerate() {
                    let terms: Vec<String> = group
                        .map(|k| {
                            WGSL[k]
                                .replace("{x}", &format!("s.g{j}.x"))
                                .replace("{y}", &format!("s.g{j}.z"))
                        })
                        .collect();
                    let v = vector(terms.len());
                    writeln!(w, "        acc{j}_{g} += {v}({});", terms.join(", ")).unwrap();
                }
            });
            if at.folded() {
                // Keep in sync with the fold of `Sums::add`: U_j = X_j − the ring's mean (its
                // sum in the order of j), at this step of the period, and U_j².
                writeln!(w, "        var total: real = 0.0;").unwrap();
                (0..n).for_each(|j| writeln!(w, "        total += s.g{j}.x;").unwrap());
                writeln!(w, "        let mean = total / real(N);\n        let fold = o + U_FOLD + i;")
                    .unwrap();
                (0..n).for_each(|j| {
                    writeln!(
                        w,
                        "        let u{j} = s.g{j}.x - mean;\n        sums[fold + {j}u * period] += u{j};\n        u2_{j} += u{j} * u{j};"
                    )
                    .unwrap()
                });
            }
            for (j, k) in pairs(n) {
                writeln!(w, "        let e{j}_{k} = s.g{j}.x - s.g{k}.x;\n        d{j}_{k} += e{j}_{k} * e{j}_{k};")
                    .unwrap();
            }
        }
        "ACC_STORE" => {
            (0..n).for_each(|j| {
                for (g, group) in acc_groups().enumerate() {
                    let width = group.len();
                    for (i, k) in group.enumerate() {
                        let part = if width == 1 { String::new() } else { format!(".{}", &"xyzw"[i..i + 1]) };
                        writeln!(w, "    sums[o + {}u] = acc{j}_{g}{part};", at.sum(k, j)).unwrap();
                    }
                }
            });
            if at.folded() {
                (0..n).for_each(|j| writeln!(w, "    sums[o + U_U2 + {j}u] = u2_{j};").unwrap());
            }
            for (p, (j, k)) in pairs(n).into_iter().enumerate() {
                writeln!(w, "    sums[o + {}u] = d{j}_{k};", at.diff2(p)).unwrap();
            }
        }
        "PERIOD_DECL" => (0..n).for_each(|j| {
            writeln!(w, "    var start{j} = s.g{j}.xz;").unwrap()
        }),
        "PERIOD_CHECK" => (0..n).for_each(|j| {
            writeln!(
                w,
                "                period_diff = max(period_diff, max(abs(s.g{j}.x - start{j}.x), abs(s.g{j}.z - start{j}.y)));"
            )
            .unwrap()
        }),
        "PERIOD_SAVE" => {
            (0..n).for_each(|j| writeln!(w, "            start{j} = s.g{j}.xz;").unwrap())
        }
        other => panic!("shaders/ring.wgsl: unknown template block {{{{{other}}}}}"),
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every generated shader parses and validates with naga, no adapter needed.
    #[test]
    fn generated_shaders_validate_with_naga() {
        for (n, noisy) in [
            (2, true),
            (3, false),
            (3, true),
            (4, false),
            (8, true),
            (16, false),
            (17, true),
            (64, false),
        ] {
            for coupling in [Coupling::Bidirectional, Coupling::Unidirectional] {
                let src = generate(n, coupling, noisy);
                assert!(
                    !src.lines().any(|l| l.trim().starts_with("{{")),
                    "unexpanded block, N = {n}"
                );
                let module = naga::front::wgsl::parse_str(&src)
                    .unwrap_or_else(|e| panic!("N = {n}: {}", e.emit_to_string(&src)));
                naga::valid::Validator::new(
                    naga::valid::ValidationFlags::all(),
                    naga::valid::Capabilities::empty(),
                )
                .validate(&module)
                .unwrap_or_else(|e| panic!("N = {n}: {}", e.emit_to_string(&src)));
            }
        }
    }

    /// The f64 shaders validate with naga's FLOAT64 capability (what wgpu's SHADER_F64 gives),
    /// and hold no f32 but the chunk's bound and the exact power of two in the noise's
    /// logarithm (the Box–Muller of noise_f64.wgsl).
    #[test]
    fn f64_shaders_validate_with_naga() {
        for (n, noisy) in [(2, false), (3, false), (3, true), (8, false), (16, false), (24, false)]
        {
            let src = generate_in(Precision::F64, n, Coupling::Bidirectional, noisy);
            assert!(src.contains("alias real = f64;"));
            let module = naga::front::wgsl::parse_str(&src)
                .unwrap_or_else(|e| panic!("N = {n}: {}", e.emit_to_string(&src)));
            naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::FLOAT64,
            )
            .validate(&module)
            .unwrap_or_else(|e| panic!("N = {n}: {}", e.emit_to_string(&src)));
            let f32_lines: Vec<&str> = src
                .lines()
                .filter(|l| l.contains("f32") && !l.trim_start().starts_with("//"))
                .filter(|l| !l.contains("bound: f32"))
                .filter(|l| !l.contains("f64(bitcast<f32>("))
                .collect();
            assert!(f32_lines.is_empty(), "N = {n}: {f32_lines:?}");
            assert_eq!(src.contains("fn ln_odd_over_2_25"), noisy);
        }
        // The f32 shader is the f32 template as before: the alias is its only difference.
        let f32 = generate(3, Coupling::Bidirectional, false);
        assert!(f32.contains("alias real = f32;"));
        assert!(f32.contains("bitcast<u32>(v) & 0x7f800000u"));
    }

    /// A ring past the pair-by-pair range keeps no pair accumulators: its shader grows as N
    /// (the fold is in `sums`), not as N².
    #[test]
    fn folded_shaders_grow_linearly() {
        let len = |n| generate(n, Coupling::Bidirectional, false).len();
        assert!(generate(17, Coupling::Bidirectional, false)
            .contains("sums[fold + 16u * period] += u16;"));
        assert!(!generate(17, Coupling::Bidirectional, false).contains("var d0_1"));
        assert!(generate(16, Coupling::Bidirectional, false).contains("var d0_1"));
        let (a, b) = (len(32) as f64, len(64) as f64);
        assert!(b / a < 2.2, "{a} -> {b}");
    }

    #[test]
    fn stencils_are_unrolled_with_ring_indices() {
        let src = generate(3, Coupling::Bidirectional, false);
        assert!(src
            .contains("d.g0 = gyro_rhs(s.g0, c0, l0, drive, s.g1.x - s.g0.x - s.g0.x + s.g2.x);"));
        assert!(src
            .contains("d.g2 = gyro_rhs(s.g2, c2, l2, drive, s.g0.x - s.g2.x - s.g2.x + s.g1.x);"));
        let uni = generate(3, Coupling::Unidirectional, false);
        assert!(uni.contains("d.g0 = gyro_rhs(s.g0, c0, l0, drive, s.g2.x - s.g0.x);"));
        // No dynamically indexed per-invocation array anywhere.
        assert!(!src.contains("array<real, ") && !src.contains("array<f32, "));
        assert!(!src.contains("threefry"));
        let noisy = generate(3, Coupling::Bidirectional, true);
        assert!(noisy.contains("    d.g2.w += w.w2;"));
        assert!(noisy.contains("let w1 = Noise(q0 * zm0, q1 * zm1, q2 * zm2);"));
        assert!(noisy.contains("fn threefry("));
    }
}
