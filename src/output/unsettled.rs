//! The points of a finished scan that had not settled, found from its rows read back: how
//! many, where, and (under `transient = "shoot"`) how the others settled; the warning of the
//! summary line and the manifest.

use crate::grid::Grid;

/// The points of a finished scan CSV that had not settled by the end of their transient
/// (bounded rows with `settled = false`): how many, and the range of every swept axis they
/// fall in.
#[derive(Clone, Debug, PartialEq)]
pub struct Unsettled {
    pub count: usize,
    pub points: usize,
    /// (axis, its smallest and largest cell among them).
    pub ranges: Vec<(String, String, String)>,
    /// Under `transient = "shoot"`: the points by how they settled.
    pub settled_by: Option<crate::output::manifest::SettledByCounts>,
}

impl Unsettled {
    /// The columns they are found from: the swept axes, `status` and `settled` (and
    /// `settled_by` under `transient = "shoot"`).
    pub fn columns(grid: &Grid) -> Vec<String> {
        let mut names: Vec<String> = grid.axes.iter().map(|a| a.param.key().to_string()).collect();
        names.extend(["status".to_string(), "settled".to_string()]);
        if grid.plan.transient == crate::physics::plan::Transient::Shoot {
            names.push("settled_by".to_string());
        }
        names
    }

    /// Find them in `table`, the rows of a scan of `grid` with (at least) the
    /// [`Unsettled::columns`].
    pub fn of_table(grid: &Grid, table: &crate::output::Table) -> Result<Unsettled, String> {
        let at = Self::columns(grid)
            .iter()
            .map(|n| {
                table.header.iter().position(|h| h == n).ok_or_else(|| format!("no column `{n}`"))
            })
            .collect::<Result<Vec<usize>, String>>()?;
        let k = grid.axes.len();
        let rows: Vec<Vec<&String>> = table
            .rows
            .iter()
            .filter(|r| r[at[k]] == "ok" && r[at[k + 1]] == "false")
            .map(|r| at[..k].iter().map(|&c| &r[c]).collect())
            .collect();
        let ranges = grid
            .axes
            .iter()
            .enumerate()
            .map(|(a, axis)| {
                let value = |r: &Vec<&String>| -> f64 {
                    match axis.param {
                        crate::grid::Param::Coupling => crate::physics::model::Coupling::ALL
                            .iter()
                            .position(|c| c.name() == *r[a])
                            .unwrap_or(0)
                            as f64,
                        _ => r[a].parse().unwrap_or(f64::NAN),
                    }
                };
                // Each cell parsed once: the order of the rows, then the one to show.
                let values: Vec<f64> = rows.iter().map(value).collect();
                let lo = (0..rows.len()).min_by(|&x, &y| values[x].total_cmp(&values[y]));
                let hi = (0..rows.len()).max_by(|&x, &y| values[x].total_cmp(&values[y]));
                // Clean numbers for a person: to the digits that tell the axis's values apart.
                let all: Vec<f64> =
                    table.rows.iter().filter_map(|r| r[at[a]].parse().ok()).collect();
                let cell = |i: Option<usize>| {
                    i.map_or(String::new(), |i| match axis.param {
                        crate::grid::Param::Coupling => rows[i][a].clone(),
                        _ if values[i].is_nan() => rows[i][a].clone(),
                        p => crate::output::shown(p, values[i], &all),
                    })
                };
                (axis.param.key().to_string(), cell(lo), cell(hi))
            })
            .collect();
        let settled_by = at.get(k + 2).map(|&c| {
            let count = |by: &str| table.rows.iter().filter(|r| r[c] == by).count();
            crate::output::manifest::SettledByCounts {
                shoot: count("shoot"),
                integrate: count("integrate"),
            }
        });
        Ok(Unsettled { count: rows.len(), points: table.rows.len(), ranges, settled_by })
    }

    /// The warning for stderr and the manifest, if any point had not settled.
    pub fn warning(&self, plan: &crate::physics::plan::Plan) -> Option<String> {
        if self.count == 0 {
            return None;
        }
        let how = match plan.transient {
            crate::physics::plan::Transient::Fixed => format!(
                "by the end of the fixed transient of {} periods (raise transient_periods, or use transient = \"auto\")",
                plan.transient_periods
            ),
            crate::physics::plan::Transient::Auto => format!(
                "within max_transient_periods = {} (raise it, or loosen settle_tolerance = {:e})",
                plan.max_transient_periods, plan.settle_tolerance
            ),
            crate::physics::plan::Transient::Shoot => format!(
                "by Newton nor by integrating up to max_transient_periods = {} (raise it, or loosen settle_tolerance = {:e})",
                plan.max_transient_periods, plan.settle_tolerance
            ),
        };
        // Where they lie, axis by axis (nothing to say for a grid without axes).
        let at: String = self
            .ranges
            .iter()
            .map(|(key, lo, hi)| match lo == hi {
                true => format!("{key} = {lo}"),
                false => format!("{key} {lo} to {hi}"),
            })
            .enumerate()
            .map(|(i, r)| format!("{}{r}", if i == 0 { "; they lie at " } else { ", " }))
            .collect();
        Some(format!(
            "{} of {} points had not settled {how}{at}, and their rows say settled = false",
            self.count, self.points
        ))
    }
}
