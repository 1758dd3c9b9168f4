//! The λ_c locus of `gyroscan boundary` as drawn over a map: its rows matched to each panel on
//! the parameters they share, by the CSV columns and the JSON beside each file.

use std::path::Path;

use super::map::Panel;
use super::{axis_value, err, unique_sorted, PlotSpec};
use crate::error::Error;
use crate::grid::Param;
use crate::output::axis_cell;
use crate::output::manifest::{fixed_beside, Manifest};

/// Match the locus in the boundary CSV `locus` to the map of `csv` on the model parameters
/// that no column of either shows, from the JSON beside each: each panel then also holds the
/// map's fixed parameters (so that the locus's rows are chosen at them), and a parameter the
/// locus fixes at another value than a panel holds is an error naming it and both values (and
/// `--where` where it is the `facet` of small multiples). A file without its JSON is matched
/// on its columns only, which a note says.
pub(super) fn match_locus(
    csv: &Path,
    locus: &Path,
    model: Option<&[(Param, f64)]>,
    facet: Option<&str>,
    panels: &mut [Panel],
) -> Result<Vec<String>, Error> {
    let mut notes = Vec::new();
    let missing = |path: &Path| {
        format!(
            "no {} beside {}: the locus is matched to the map on the CSV columns only",
            Manifest::path_for(path).display(),
            path.display()
        )
    };
    if model.is_none() {
        notes.push(missing(csv));
    }
    let map_fixed = model.unwrap_or_default();
    let locus_fixed = fixed_beside(locus).map_err(|e| err(csv, e))?.unwrap_or_else(|| {
        notes.push(missing(locus));
        Vec::new()
    });
    for panel in panels.iter_mut() {
        for &(p, v) in map_fixed {
            if !panel.held.iter().any(|(k, _)| k == p.key()) {
                panel.held.push((p.key().to_string(), v));
            }
        }
        for &(p, v) in locus_fixed.iter().filter(|(p, _)| *p != Param::Lambda) {
            let Some(&(_, w)) = panel.held.iter().find(|(k, _)| k == p.key()) else { continue };
            if w == v {
                continue;
            }
            let key = p.key();
            let hint = match facet == Some(key) {
                true => format!("draw its panel alone with --where {key}={}", axis_cell(p, v)),
                false => "compute the locus there, or draw that map".to_string(),
            };
            return Err(Error::Usage(format!(
                "plot: the boundary CSV {}: its locus is of {key} = {}, the map of {key} = {}: {hint}",
                locus.display(),
                axis_cell(p, v),
                axis_cell(p, w)
            )));
        }
    }
    Ok(notes)
}

/// The (x, y) points of the λ_c locus in a boundary CSV, sorted along the other axis: its rows
/// at the values the panel holds (`held`, parameter columns of the map). A parameter column of
/// the locus that the panel holds at a value the locus does not have, or that varies in the
/// locus while the map has no such column, is an error naming it and the values.
pub(super) fn read_locus(
    path: &Path,
    spec: &PlotSpec,
    held: &[(String, f64)],
) -> Result<Vec<(f64, f64)>, Error> {
    let bad = |m: String| Error::Usage(format!("plot: the boundary CSV {}: {m}", path.display()));
    let table = crate::output::csv::read_table(path).map_err(bad)?;
    let header = table.header;
    let find = |n: &str| header.iter().position(|h| h == n);
    let lc = find("lambda_c")
        .ok_or_else(|| bad("no column `lambda_c`: is it a `gyroscan boundary` CSV?".into()))?;
    let (other, lambda_is_x) = match (spec.x.as_str(), spec.y.as_str()) {
        ("lambda", y) => (y.to_string(), true),
        (x, "lambda") => (x.to_string(), false),
        _ => {
            return Err(bad("the locus is drawn on maps with `lambda` on one of their axes".into()))
        }
    };
    let oc = find(&other).ok_or_else(|| bad(format!("no column `{other}`")))?;
    let records: Vec<::csv::StringRecord> =
        table.rows.into_iter().map(::csv::StringRecord::from).collect();
    // The locus's other parameter columns, matched to the panel's.
    let mut keep = vec![true; records.len()];
    for (k, key) in header.iter().enumerate().take(lc) {
        if k == oc || Param::from_key(key).is_none() {
            continue;
        }
        let value = |r: &::csv::StringRecord| axis_value(path, key, &r[k]).ok();
        let values = unique_sorted(records.iter().filter_map(value).collect());
        let shown = |vs: &[f64], p: Param| {
            vs.iter().map(|&v| axis_cell(p, v)).collect::<Vec<_>>().join(", ")
        };
        let param = Param::from_key(key).expect("checked");
        match held.iter().find(|(h, _)| h == key) {
            Some(&(_, v)) => {
                if !values.contains(&v) {
                    return Err(bad(format!(
                        "its locus is of {key} = {}, the map of {key} = {}: compute the locus there, or draw that map",
                        shown(&values, param),
                        axis_cell(param, v)
                    )));
                }
                for (keep, r) in keep.iter_mut().zip(&records) {
                    *keep &= value(r) == Some(v);
                }
            }
            None if values.len() > 1 => {
                return Err(bad(format!(
                    "its locus varies `{key}` ({}), which the map holds at no value: draw a map with a `{key}` column",
                    shown(&values, param)
                )))
            }
            None => {}
        }
    }
    let mut pts = Vec::new();
    for rec in records.iter().zip(&keep).filter(|(_, k)| **k).map(|(r, _)| r) {
        let (l, o): (f64, f64) = match (rec[lc].parse(), rec[oc].parse()) {
            (Ok(l), Ok(o)) => (l, o),
            _ => continue,
        };
        if l.is_finite() {
            pts.push(if lambda_is_x { (l, o) } else { (o, l) });
        }
    }
    if lambda_is_x {
        pts.sort_by(|a, b| a.1.total_cmp(&b.1));
    } else {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Ok(pts)
}
