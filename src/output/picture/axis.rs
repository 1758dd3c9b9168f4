//! How one axis of a map is drawn. Cells are placed in plot coordinates: the value itself on a
//! linear axis, its log10 on an axis whose values are geometrically spaced (a `scale = "log"`
//! axis of the grid), and its index on a categorical axis (a list of a few unevenly spaced
//! values, and always `n` and `coupling`): one equal band per value, labelled with it. Tick
//! labels use one format per axis, exact zero as 0.

use crate::grid::Param;

/// How the values of an axis are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Linear,
    Log,
    Bands,
}

/// One axis of a map: its sorted distinct values and how they are laid out.
#[derive(Clone, Debug)]
pub struct MapAxis {
    pub kind: Kind,
    pub values: Vec<f64>,
    param: Option<Param>,
}

/// Whether sorted `v` are evenly spaced (to rounding).
fn evenly_spaced(v: &[f64]) -> bool {
    let step = (v[v.len() - 1] - v[0]) / (v.len() - 1) as f64;
    let tol = 1e-6 * step.abs().max(f64::MIN_POSITIVE);
    v.windows(2).all(|w| ((w[1] - w[0]) - step).abs() <= tol)
}

impl MapAxis {
    /// The axis of CSV column `column` over sorted distinct `values`.
    pub fn new(column: &str, values: Vec<f64>) -> MapAxis {
        let param = Param::from_key(column);
        let kind = if matches!(param, Some(Param::N | Param::Coupling)) {
            Kind::Bands
        } else if values.len() < 3 || evenly_spaced(&values) {
            Kind::Linear
        } else if values.iter().all(|&v| v > 0.0)
            && evenly_spaced(&values.iter().map(|v| v.ln()).collect::<Vec<_>>())
        {
            Kind::Log
        } else {
            Kind::Bands
        };
        MapAxis { kind, values, param }
    }

    /// The plot coordinate of value `v`: between two values of a categorical axis, in
    /// proportion between their bands; outside the values, extrapolated from the nearest two.
    pub fn at(&self, v: f64) -> f64 {
        match self.kind {
            Kind::Linear => v,
            Kind::Log => v.log10(),
            Kind::Bands => {
                let x = &self.values;
                if x.len() == 1 {
                    return 0.0;
                }
                let k = x.partition_point(|&a| a < v).clamp(1, x.len() - 1);
                (k - 1) as f64 + (v - x[k - 1]) / (x[k] - x[k - 1])
            }
        }
    }

    /// The edges of the cells in plot coordinates: midpoints between values, the ends half a
    /// gap outside (half a band on a categorical axis).
    pub fn edges(&self) -> Vec<f64> {
        let t: Vec<f64> = match self.kind {
            Kind::Bands => (0..self.values.len()).map(|i| i as f64).collect(),
            _ => self.values.iter().map(|&v| self.at(v)).collect(),
        };
        if t.len() == 1 {
            let d = match self.kind {
                Kind::Bands => 0.5,
                _ if t[0] == 0.0 => 0.5,
                _ => t[0].abs() * 0.05,
            };
            return vec![t[0] - d, t[0] + d];
        }
        let mut e = vec![t[0] - (t[1] - t[0]) / 2.0];
        e.extend(t.windows(2).map(|w| (w[0] + w[1]) / 2.0));
        e.push(t[t.len() - 1] + (t[t.len() - 1] - t[t.len() - 2]) / 2.0);
        e
    }

    /// How many tick labels to ask for.
    pub fn ticks(&self) -> usize {
        match self.kind {
            Kind::Bands => self.values.len(),
            _ => 8,
        }
    }

    /// The tick label at plot coordinate `t` on an axis spanning `lo..hi` (plot coordinates):
    /// a value's own label on a categorical axis (none between bands), the value on a
    /// logarithmic one, one format for the whole range on a linear one.
    pub fn label(&self, t: f64, lo: f64, hi: f64) -> String {
        match self.kind {
            Kind::Bands => {
                let i = t.round();
                if (t - i).abs() > 1e-6 || i < 0.0 || i as usize >= self.values.len() {
                    return String::new();
                }
                let v = self.values[i as usize];
                match self.param {
                    Some(p) => crate::output::shown(p, v, &self.values),
                    None => crate::output::cell(crate::output::rounded(v, &self.values)),
                }
            }
            Kind::Log => format!("{:.1e}", 10f64.powf(t)),
            Kind::Linear => linear_label(t, lo, hi),
        }
    }
}

/// A tick label at `v` on a linear range `lo..hi`: every label of the range in one format,
/// fixed-point with as many decimals as the tick spacing needs, or scientific when the range's
/// magnitude is below 1e-3 or from 1e6 up; exact zero (to the range's rounding) as 0.
pub fn linear_label(v: f64, lo: f64, hi: f64) -> String {
    let magnitude = lo.abs().max(hi.abs());
    let step = ((hi - lo).abs() / 10.0).max(f64::MIN_POSITIVE);
    number(v, step, magnitude)
}

/// `v` written for a scale whose ticks are about `step` apart and whose largest value is
/// about `magnitude`.
fn number(v: f64, step: f64, magnitude: f64) -> String {
    if v.abs() <= 1e-9 * magnitude.max(step) {
        return "0".to_string();
    }
    if magnitude != 0.0 && !(1e-3..1e6).contains(&magnitude) {
        // NaN (a degenerate range) counts as one digit, as i64 does it.
        let digits = ((magnitude / step).log10().ceil() as i64 - 1).clamp(0, 4) as usize;
        return format!("{v:.digits$e}");
    }
    let decimals = (-step.log10()).ceil().clamp(0.0, 8.0) as usize;
    format!("{v:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spacing_decides_the_kind() {
        let lin = MapAxis::new("lambda", vec![-0.9, -0.88, -0.86, -0.84]);
        assert_eq!(lin.kind, Kind::Linear);
        let log = MapAxis::new("A_d", vec![1e-4, 1e-3, 1e-2, 1e-1]);
        assert_eq!(log.kind, Kind::Log);
        assert_eq!(MapAxis::new("n", vec![3.0, 4.0, 5.0]).kind, Kind::Bands);
        assert_eq!(MapAxis::new("Omega_z", vec![0.0, 308.0, 1000.0]).kind, Kind::Bands);
        // Log: equal steps in log10; bands: one per value, in between in proportion.
        assert!((log.at(1e-2) - log.at(1e-3) - 1.0).abs() < 1e-12);
        let n = MapAxis::new("n", vec![3.0, 4.0, 8.0]);
        assert_eq!((n.at(4.0), n.at(8.0), n.at(6.0)), (1.0, 2.0, 1.5));
        assert_eq!(n.edges(), [-0.5, 0.5, 1.5, 2.5]);
        assert_eq!(n.label(2.0, -0.5, 2.5), "8");
        assert_eq!(n.label(1.5, -0.5, 2.5), "");
    }

    #[test]
    fn cell_edges_are_midpoints_in_plot_coordinates() {
        assert_eq!(MapAxis::new("lambda", vec![0.0, 1.0, 2.0]).edges(), [-0.5, 0.5, 1.5, 2.5]);
        assert_eq!(MapAxis::new("lambda", vec![2.0]).edges(), [1.9, 2.1]);
        let log = MapAxis::new("A_d", vec![1e-4, 1e-3, 1e-2]).edges();
        for (e, want) in log.iter().zip([-4.5, -3.5, -2.5, -1.5]) {
            assert!((e - want).abs() < 1e-12, "{log:?}");
        }
    }

    #[test]
    fn ticks_keep_one_format_per_axis() {
        let a: Vec<String> =
            [8e-4, 1e-3, 1.8e-3, 2e-3].iter().map(|&v| linear_label(v, 1e-4, 2e-3)).collect();
        assert_eq!(a, ["0.0008", "0.0010", "0.0018", "0.0020"]);
        let small: Vec<String> =
            [2e-5, 1e-4].iter().map(|&v| linear_label(v, 1e-5, 1e-4)).collect();
        assert_eq!(small, ["2.0e-5", "1.0e-4"]);
        assert_eq!(linear_label(-1.11e-16, -0.5, 0.5), "0");
        assert_eq!(linear_label(-0.885, -0.9, -0.86), "-0.885");
        assert_eq!(linear_label(49000.0, 4.9e4, 5.4e4), "49000");
        assert_eq!(linear_label(2.5e6, 1e6, 5e6), "2.5e6");
        assert_eq!(linear_label(300.0, 0.0, 1000.0), "300");
        let log = MapAxis::new("A_d", vec![1e-4, 1e-3, 1e-2]);
        assert_eq!(log.label(-3.0, -4.5, -1.5), "1.0e-3");
    }
}
