//! Slices of a scan: `KEY=VALUE` choices ([`Where`]) that fix a parameter at the grid value
//! nearest to VALUE, and the facets of the swept axes that a two-axis output (a heatmap
//! matrix, a map) does not show: one output per combination of their values.

use std::str::FromStr;

use super::axis_cell;
use crate::error::Error;
use crate::grid::{Grid, Param};
use crate::physics::model::Coupling;

/// `KEY=VALUE`: fix parameter KEY at the value nearest VALUE (a number, or for `coupling` a
/// topology's name).
#[derive(Clone, Debug, PartialEq)]
pub struct Where {
    pub key: String,
    pub value: String,
}

impl FromStr for Where {
    type Err = String;

    fn from_str(s: &str) -> Result<Where, String> {
        match s.split_once('=') {
            Some((k, v)) if !k.trim().is_empty() && !v.trim().is_empty() => {
                Ok(Where { key: k.trim().to_string(), value: v.trim().to_string() })
            }
            _ => Err(format!("`{s}`: write KEY=VALUE, e.g. Omega_z=308")),
        }
    }
}

impl std::fmt::Display for Where {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{}={}", self.key, self.value)
    }
}

/// The index of the value in `values` (of parameter `param`) nearest `asked`, and whether it
/// is `asked` itself; the error says why `asked` is not a value of `param`.
pub fn nearest(values: &[f64], param: Param, asked: &str) -> Result<(usize, bool), String> {
    let want = match param {
        Param::Coupling => match Coupling::ALL.iter().position(|c| c.name() == asked) {
            Some(i) => i as f64,
            None => {
                let names: Vec<&str> = Coupling::ALL.iter().map(|c| c.name()).collect();
                return Err(format!("`{asked}` is not a topology; choose {}", names.join(" or ")));
            }
        },
        _ => {
            asked.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                format!("`{asked}` is not a number (a value of `{}`)", param.key())
            })?
        }
    };
    let (i, _) = values
        .iter()
        .enumerate()
        .min_by(|a, b| (a.1 - want).abs().total_cmp(&(b.1 - want).abs()))
        .ok_or_else(|| format!("`{}` has no values", param.key()))?;
    // The value as messages show it ([`super::shown`]) counts as that value.
    Ok((i, values[i] == want || super::rounded(values[i], values) == want))
}

/// What a slice of a grid keeps: the axes it fixes, and the swept axes it leaves free.
#[derive(Clone, Debug, PartialEq)]
pub struct GridSlice {
    /// (axis, value index) of every axis a [`Where`] fixed, in grid order.
    pub fixed: Vec<(usize, usize)>,
    /// The axes of more than one value that no [`Where`] fixed, in grid order.
    pub free: Vec<usize>,
    /// For every [`Where`] that was not a value of the grid: which value it took instead.
    pub notes: Vec<String>,
}

impl GridSlice {
    /// `grid` seen through `wheres`; each KEY must be an axis of the grid.
    pub fn new(grid: &Grid, wheres: &[Where]) -> Result<GridSlice, Error> {
        let mut fixed = Vec::new();
        let mut notes = Vec::new();
        for w in wheres {
            let bad = |m: String| Error::Usage(format!("{w}: {m}"));
            let Some(k) = grid.axes.iter().position(|a| a.param.key() == w.key) else {
                let keys: Vec<&str> = grid.axes.iter().map(|a| a.param.key()).collect();
                return Err(bad(format!(
                    "`{}` is not an axis of this grid; its axes: {}",
                    w.key,
                    keys.join(", ")
                )));
            };
            if fixed.iter().any(|&(a, _)| a == k) {
                return Err(bad(format!("`{}` is chosen twice", w.key)));
            }
            let axis = &grid.axes[k];
            let values = axis.values();
            let (i, exact) = nearest(&values, axis.param, &w.value).map_err(bad)?;
            if !exact {
                notes.push(format!(
                    "{w}: the nearest value of the grid is {}",
                    super::shown(axis.param, values[i], &values)
                ));
            }
            fixed.push((k, i));
        }
        fixed.sort();
        let free = (0..grid.axes.len())
            .filter(|&k| grid.axes[k].steps > 1 && !fixed.iter().any(|&(a, _)| a == k))
            .collect();
        Ok(GridSlice { fixed, free, notes })
    }

    /// Every combination of the values of the free axes after the first two (the facets of a
    /// two-axis output), each with the fixed axes, in grid order; one empty facet when there are
    /// no more than two free axes.
    pub fn facets(&self, grid: &Grid) -> Vec<Vec<(usize, usize)>> {
        let extra = self.free.iter().skip(2).copied().collect::<Vec<_>>();
        let count: usize = extra.iter().map(|&k| grid.axes[k].steps).product();
        (0..count)
            .map(|mut c| {
                let mut facet = self.fixed.clone();
                for &k in extra.iter().rev() {
                    facet.push((k, c % grid.axes[k].steps));
                    c /= grid.axes[k].steps;
                }
                facet.sort();
                facet
            })
            .collect()
    }
}

/// `KEY=VALUE` for each axis of `facet` that has more than one value in `grid`, joined by
/// dots (`Omega_z=308`, `n=3.Omega_z=308`): the part of an output's name that says its slice.
pub fn facet_name(grid: &Grid, facet: &[(usize, usize)]) -> String {
    facet
        .iter()
        .filter(|&&(k, _)| grid.axes[k].steps > 1)
        .map(|&(k, i)| {
            let a = &grid.axes[k];
            format!("{}={}", a.param.key(), axis_cell(a.param, a.value(i)))
        })
        .collect::<Vec<_>>()
        .join(".")
}

/// The values of axis `k` of `grid` as messages show them ([`super::shown`]).
pub fn axis_cells(grid: &Grid, k: usize) -> Vec<String> {
    let a = &grid.axes[k];
    let values = a.values();
    values.iter().map(|&v| super::shown(a.param, v, &values)).collect()
}

/// The index of the grid point whose axis `k` takes value `index[k]`.
pub fn point_index(grid: &Grid, index: &[usize]) -> usize {
    grid.axes.iter().zip(index).fold(0, |p, (a, &i)| p * a.steps + i)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Grid {
        Grid::from_toml(
            "[axes]\nA_d = [1e-3, 2e-3]\nlambda = [-0.9, -0.8, -0.7]\nOmega_z = [0, 308, 1000]\n",
        )
        .unwrap()
    }

    #[test]
    fn a_where_takes_the_nearest_value_and_says_so() {
        let g = grid();
        let w: Where = "Omega_z=300".parse().unwrap();
        let s = GridSlice::new(&g, &[w]).unwrap();
        assert_eq!(s.fixed, [(2, 1)]);
        assert_eq!(s.free, [0, 1]);
        assert_eq!(s.notes, ["Omega_z=300: the nearest value of the grid is 308"]);
        let exact = GridSlice::new(&g, &["Omega_z=1000".parse().unwrap()]).unwrap();
        assert!(exact.notes.is_empty());
        let e = GridSlice::new(&g, &["n=3".parse().unwrap()]).unwrap_err().to_string();
        assert!(
            e.contains("`n` is not an axis of this grid; its axes: A_d, lambda, Omega_z"),
            "{e}"
        );
        assert!("Omega_z".parse::<Where>().is_err());
        let e = GridSlice::new(&g, &["lambda=x".parse().unwrap()]).unwrap_err().to_string();
        assert!(e.contains("not a number"), "{e}");
    }

    #[test]
    fn facets_cover_the_extra_axes_in_grid_order() {
        let g = grid();
        let s = GridSlice::new(&g, &[]).unwrap();
        let f = s.facets(&g);
        assert_eq!(f, [vec![(2, 0)], vec![(2, 1)], vec![(2, 2)]]);
        assert_eq!(facet_name(&g, &f[1]), "Omega_z=308");
        // Point (A_d 1, lambda 2, Omega_z 1) is 1·9 + 2·3 + 1.
        assert_eq!(point_index(&g, &[1, 2, 1]), 16);
        assert_eq!(g.point(16).coords, [2e-3, -0.7, 308.0]);
        let one = GridSlice::new(&g, &["lambda=-0.8".parse().unwrap()]).unwrap();
        assert_eq!(one.free, [0, 2]);
        assert_eq!(one.facets(&g), [vec![(1, 1)]]);
    }
}
