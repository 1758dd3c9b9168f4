//! A grid written back as TOML with every default made explicit: what the manifest records,
//! and what `gyroscan scan --manifest` reads to run the same grid again. Reading it back gives
//! the same [`Grid`] (a test checks this), so the same points and the same bytes.

use std::fmt::Write;

use super::{Grid, Param, Scale};

/// A float as TOML reads it back to the same f64 (Rust's shortest round-trip form).
pub(super) fn float(v: f64) -> String {
    let s = format!("{v:?}");
    if s.contains(['.', 'e', 'E']) || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

fn floats(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|&x| float(x)).collect();
    format!("[{}]", items.join(", "))
}

impl Grid {
    /// The grid as a TOML grid file, every key written out.
    pub fn resolved_toml(&self) -> String {
        let mut s = String::new();
        let w = &mut s;
        let swept = |p: Param| self.axes.iter().any(|a| a.param == p);
        let b = &self.base;
        writeln!(w, "[model]").unwrap();
        if !swept(Param::N) {
            writeln!(w, "n = {}", b.n).unwrap();
        }
        if !swept(Param::Coupling) {
            writeln!(w, "coupling = \"{}\"", b.coupling.name()).unwrap();
        }
        for p in Param::ALL {
            if matches!(p, Param::N | Param::Coupling) || swept(p) {
                continue;
            }
            if b.masses.is_some() && matches!(p, Param::Mass | Param::MassSpread) {
                continue;
            }
            writeln!(w, "{} = {}", p.key(), float(p.get(b))).unwrap();
        }
        if let Some(m) = &b.masses {
            writeln!(w, "masses = {}", floats(m)).unwrap();
        }
        writeln!(w, "\n[axes]").unwrap();
        for a in &self.axes {
            let value = match (&a.scale, a.param) {
                (_, Param::Coupling) => {
                    let names: Vec<String> = a
                        .values()
                        .iter()
                        .map(|&v| format!("\"{}\"", Param::coupling_of(v).name()))
                        .collect();
                    format!("[{}]", names.join(", "))
                }
                (Scale::List(v), _) => floats(v),
                (Scale::Linear, _) => {
                    format!(
                        "{{ from = {}, to = {}, steps = {} }}",
                        float(a.from),
                        float(a.to),
                        a.steps
                    )
                }
                (Scale::Log, _) => format!(
                    "{{ from = {}, to = {}, steps = {}, scale = \"log\" }}",
                    float(a.from),
                    float(a.to),
                    a.steps
                ),
            };
            writeln!(w, "{} = {value}", a.param.key()).unwrap();
        }
        super::plan_keys::write_integration(&self.plan, self.initial.is_some(), w);
        if let Some(init) = &self.initial {
            writeln!(w, "\n[initial]").unwrap();
            for (key, v) in [("x", &init.x), ("vx", &init.vx), ("y", &init.y), ("vy", &init.vy)] {
                writeln!(w, "{key} = {}", floats(v)).unwrap();
            }
        }
        writeln!(w, "\n[boundary]\ntolerance = {}", float(self.boundary_tolerance)).unwrap();
        if let Some(r) = &self.refine {
            writeln!(w, "\n[refine]\nlevels = {}", r.levels).unwrap();
            match &r.on {
                super::RefineOn::Class => writeln!(w, "on = \"class\"").unwrap(),
                super::RefineOn::Pattern => writeln!(w, "on = \"pattern\"").unwrap(),
                super::RefineOn::Column { name, threshold } => {
                    writeln!(w, "on = \"{name}\"\nthreshold = {}", float(*threshold)).unwrap()
                }
            }
            if let Some(m) = r.max_points {
                writeln!(w, "max_points = {m}").unwrap();
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Written back and read again, every kind of grid is the same grid.
    #[test]
    fn resolved_grid_reads_back_as_the_same_grid() {
        let grids = [
            super::super::DEFAULT_GRID.to_string(),
            include_str!("../../examples/fig12.toml").to_string(),
            include_str!("../../examples/drift.toml").to_string(),
            "[model]\nn = 3\nmasses = [1e-9, 1.1e-9, 0.95e-9]\n[axes]\nA_d = { from = 1e-4, to = 1e-2, steps = 5, scale = \"log\" }\n\
             coupling = [\"unidirectional\", \"bidirectional\"]\n[integration]\ninitial_conditions = 3\n"
                .to_string(),
            "[axes]\nlambda = [-0.9, -0.8]\n[integration]\nsweep = \"down\"\nmeasure_periods = 7\nwindows = 3\n".to_string(),
            "[model]\nn = 2\n[initial]\nx = [1e-3, 0]\nvy = [0, 0.5]\n[boundary]\ntolerance = 3e-8\n".to_string(),
        ];
        for text in grids {
            let g = Grid::from_toml(&text).unwrap();
            let again = g.resolved_toml();
            let h = Grid::from_toml(&again).unwrap_or_else(|e| panic!("{e}\n{again}"));
            assert_eq!(g, h, "{again}");
            assert_eq!(again, h.resolved_toml());
        }
    }
}
