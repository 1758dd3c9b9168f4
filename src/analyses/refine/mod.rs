//! Maps that refine themselves where the region changes (`[refine]` in a grid file): the
//! grid's axes are level 0; every level halves the spacing of the two or three refined axes
//! (the numeric ones with `from`, `to`, `steps`), and only the cells whose corner points differ
//! (in class, in class or pattern, or on either side of a threshold of a numeric column) are
//! split, their new points computed as one batch per level. Axes that are lists of values (`n`,
//! `coupling`, a handful of Ω_z) are not refined: each combination of their values is a
//! refinement of its own.
//!
//! A point is named by its index on the finest lattice (every refined axis with
//! (steps − 1) · 2^levels + 1 values, the others with their own): its model, its seed and its
//! noise key depend on that index alone (the model's `point` is the index flattened over the
//! finest lattice), so its row is the same whichever level first needed it, and whatever
//! threads, chunks or backend batches computed it. A point's level is the coarsest level whose
//! lattice holds it.

mod edge;

use std::collections::{HashMap, HashSet};

use crate::engine::backend::Integrator;
use crate::engine::evaluate::points_of;
use crate::error::{Error, GridError};
use crate::grid::{Axis, Grid, Param, Refine, RefineOn, Scale};
use crate::output::{columns, row_at, Table};
use crate::physics::model::Physical;
use crate::physics::observables::Observables;

/// A refinement's lattice: which axes are refined, the finest lattice of every axis.
pub struct Lattice {
    /// The grid's axes on the finest level (refined ones with more values).
    pub fine: Vec<Axis>,
    /// Positions (in the grid's axis order) of the refined axes.
    pub refined: Vec<usize>,
    /// 2^levels: the spacing of level 0 on the finest lattice.
    pub stride: usize,
}

impl Lattice {
    /// The lattice of `grid`'s `[refine]`, or the key error that makes it impossible.
    pub fn of(grid: &Grid, refine: &Refine) -> Result<Lattice, GridError> {
        let refined: Vec<usize> = (0..grid.axes.len())
            .filter(|&k| {
                let a = &grid.axes[k];
                a.steps >= 2
                    && !matches!(a.scale, Scale::List(_))
                    && !matches!(a.param, Param::N | Param::Coupling)
            })
            .collect();
        if !(2..=3).contains(&refined.len()) {
            return Err(GridError::key(
                "refine",
                format!(
                    "refines two or three numeric axes given by from, to and steps; this grid has {} ({}): give the map two or three such axes, or drop [refine]",
                    refined.len(),
                    refined.iter().map(|&k| grid.axes[k].param.key()).collect::<Vec<_>>().join(", ")
                ),
            ));
        }
        let stride = 1usize << refine.levels;
        let fine: Vec<Axis> = grid
            .axes
            .iter()
            .enumerate()
            .map(|(k, a)| match refined.contains(&k) {
                true => Axis { steps: (a.steps - 1) * stride + 1, ..a.clone() },
                false => a.clone(),
            })
            .collect();
        let points: u128 = fine.iter().map(|a| a.steps as u128).product();
        if points > u64::MAX as u128 / 2 {
            return Err(GridError::key(
                "refine.levels",
                format!("{} levels make a finest lattice of {points} points, too many to index: use fewer", refine.levels),
            ));
        }
        Ok(Lattice { fine, refined, stride })
    }

    /// The axis values of the finest-lattice point `index` (one index per axis).
    pub fn coords(&self, index: &[usize]) -> Vec<f64> {
        self.fine.iter().zip(index).map(|(a, &i)| a.value(i)).collect()
    }

    /// The index flattened over the finest lattice (row-major, the last axis fastest).
    pub fn flat(&self, index: &[usize]) -> u64 {
        self.fine.iter().zip(index).fold(0u64, |f, (a, &i)| f * a.steps as u64 + i as u64)
    }

    /// The level of the point `index`: the coarsest whose lattice holds it.
    pub fn level(&self, index: &[usize]) -> u32 {
        let levels = self.stride.trailing_zeros();
        let finest = self.refined.iter().map(|&k| index[k].trailing_zeros().min(levels)).min();
        levels - finest.unwrap_or(levels)
    }
}

/// A refined map: every evaluated point (finest-lattice index and its CSV row), in lattice
/// order, the points each level holds, and why it stopped early, if it did.
pub struct Refined {
    /// The long CSV's header: the scan's columns, `level`, `i_KEY` of every axis.
    pub header: Vec<String>,
    pub points: Vec<(Vec<usize>, Vec<String>)>,
    pub per_level: Vec<usize>,
    pub stopped: Option<String>,
    /// Cells split, per level: (level, lower corner).
    pub split: HashSet<(u32, Vec<usize>)>,
    pub lattice: Lattice,
}

/// The maps an edge table is drawn over (see [`Refined::edge_maps`]).
struct EdgeMaps<'g, 'r> {
    on: &'g RefineOn,
    at: Cells,
    /// The axes that are not refined.
    others: Vec<usize>,
    header: Vec<String>,
    fine: &'r [Axis],
}

impl EdgeMaps<'_, '_> {
    /// How many maps: one per combination of the other axes' values.
    fn combos(&self) -> usize {
        self.others.iter().map(|&k| self.fine[k].steps).product()
    }

    /// A finest-lattice index with the other axes at combination `combo` (row-major).
    fn index(&self, combo: usize) -> Vec<usize> {
        let mut index = vec![0; self.fine.len()];
        let mut c = combo;
        for &k in self.others.iter().rev() {
            index[k] = c % self.fine[k].steps;
            c /= self.fine[k].steps;
        }
        index
    }

    /// The other axes' cells at `index`.
    fn fixed(&self, index: &[usize]) -> Vec<String> {
        let cell =
            |k: usize| crate::output::axis_cell(self.fine[k].param, self.fine[k].value(index[k]));
        self.others.iter().map(|&k| cell(k)).collect()
    }

    /// The value of axis `k` at half-lattice point `h`: halfway between its neighbours.
    fn half(&self, k: usize, h: i64) -> f64 {
        let a = &self.fine[k];
        0.5 * (a.value((h / 2) as usize) + a.value(((h + 1) / 2) as usize))
    }

    /// What a row's cell is compared on.
    fn key(&self, row: &[String]) -> String {
        key_of(self.on, row, &self.at)
    }
}

/// Where in a row the refinement looks: the `class` and `pattern` cells, the numeric column's.
struct Cells {
    class: usize,
    pattern: usize,
    column: Option<usize>,
}

/// What the corners of a cell are compared on, from a point's CSV row (so that a resumed run,
/// which has only the rows, decides as the first did).
fn key_of(on: &RefineOn, row: &[String], at: &Cells) -> String {
    match on {
        RefineOn::Class => row[at.class].clone(),
        RefineOn::Pattern => format!("{} {}", row[at.class], row[at.pattern]),
        RefineOn::Column { threshold, .. } => {
            let v: f64 = at.column.and_then(|c| row[c].parse().ok()).unwrap_or(f64::NAN);
            match v.is_nan() {
                true => "none".to_string(),
                false => (v > *threshold).to_string(),
            }
        }
    }
}

/// The header of a refined map's long CSV.
pub fn header(grid: &Grid) -> Vec<String> {
    let mut header = columns(grid);
    header.push("level".into());
    header.extend(grid.axes.iter().map(|a| format!("i_{}", a.param.key())));
    header
}

/// The numeric column `name` of a ring of `n`, or the key error listing those there are.
fn column_index(name: &str, n: usize) -> Result<usize, GridError> {
    let names = Observables::numeric_names(n);
    names.iter().position(|c| c == name).ok_or_else(|| {
        GridError::key(
            "refine.on",
            format!(
                "`{name}` is no column to refine on: \"class\", \"pattern\", or a numeric column with a threshold ({})",
                names.join(", ")
            ),
        )
    })
}

/// The model of the finest-lattice point `index`.
fn model_at(grid: &Grid, lattice: &Lattice, index: &[usize]) -> Physical {
    let mut m = grid.base.clone();
    for (a, v) in lattice.fine.iter().zip(lattice.coords(index)) {
        a.param.set(&mut m, v);
    }
    m.point = lattice.flat(index);
    m
}

/// The lattice of `grid`'s `[refine]` and the column it refines on, or the key error.
pub fn check(grid: &Grid) -> Result<(Lattice, Option<usize>), GridError> {
    let refine = grid.refine.as_ref().expect("a grid with [refine]");
    let lattice = Lattice::of(grid, refine)?;
    let column = match &refine.on {
        RefineOn::Column { name, .. } => Some(column_index(name, grid.base.n)?),
        _ => None,
    };
    if grid.axes.iter().any(|a| a.param == Param::N && a.steps > 1) && column.is_some() {
        return Err(GridError::key(
            "refine.on",
            "a numeric column to refine on is per ring size; with an `n` axis refine on \"class\" or \"pattern\"",
        ));
    }
    Ok((lattice, column))
}

/// Refine the map of `grid` on `integrator`: level 0 (the grid's own points), then each level's
/// new points in one call of the point pipeline.
pub fn refine(integrator: &dyn Integrator, grid: &Grid) -> Result<Refined, Error> {
    refine_within(integrator, grid, Within::default(), &mut |_| Ok(()))
}

/// What takes each chunk's rows as they are computed.
pub type Keep<'a> = dyn FnMut(&[Vec<String>]) -> Result<(), Error> + 'a;

/// What bounds and resumes a refinement.
#[derive(Default)]
pub struct Within {
    /// The most points, and what that many would cost in words (the cost estimate).
    pub cost: Option<(u64, String)>,
    /// Points per call of the point pipeline (each call's rows go to `done` as they come).
    pub chunk: Option<usize>,
    /// Rows of an unfinished run of the same grid (its partial CSV), kept as they are.
    pub resumed: Vec<Vec<String>>,
}

/// [`refine`] within `within`; `done` is given the rows of every chunk of new points as soon
/// as they are computed (what a killed run leaves to resume from).
pub fn refine_within(
    integrator: &dyn Integrator,
    grid: &Grid,
    within: Within,
    done_rows: &mut Keep<'_>,
) -> Result<Refined, Error> {
    let refine = grid.refine.as_ref().expect("a grid with [refine]");
    let (lattice, column) =
        check(grid).map_err(|source| Error::Grid { path: "the grid".into(), source })?;
    let header = header(grid);
    let find = |name: &str| header.iter().position(|h| h == name).expect("a column");
    let at = Cells {
        class: find("class"),
        pattern: find("pattern"),
        column: column.map(|c| grid.axes.len() + c),
    };
    let axes = grid.axes.len();
    let index_of = |row: &[String]| -> Option<Vec<usize>> {
        row[row.len() - axes..].iter().map(|c| c.parse().ok()).collect()
    };
    let d = lattice.refined.len();
    let s0 = lattice.stride;
    let mut done: HashMap<Vec<usize>, Vec<String>> = HashMap::new();
    for row in within.resumed {
        if let Some(ix) = index_of(&row).filter(|_| row.len() == header.len()) {
            done.insert(ix, row);
        }
    }
    let mut per_level = Vec::new();
    let mut stopped = None;
    let mut split = HashSet::new();
    // Level 0: every point of the grid, at its place on the finest lattice.
    let mut due: Vec<Vec<usize>> = (0..grid.len())
        .map(|i| {
            let mut k = i;
            let mut index = vec![0; axes];
            for (a, axis) in grid.axes.iter().enumerate().rev() {
                let j = k % axis.steps;
                k /= axis.steps;
                index[a] = if lattice.refined.contains(&a) { j * s0 } else { j };
            }
            index
        })
        .collect();
    // Level 0's cells: each lower corner of the level-0 lattice, its cell of size s0.
    let mut cells: Vec<Vec<usize>> = due
        .iter()
        .filter(|ix| lattice.refined.iter().all(|&k| ix[k] + s0 < lattice.fine[k].steps))
        .cloned()
        .collect();
    let mut size = s0;
    let kept = |level: u32| match level {
        0 => "nothing is written",
        _ => "the levels before it are written",
    };
    for level in 0..=refine.levels {
        due.sort();
        due.dedup();
        // The points of this level (those of earlier ones are there already).
        due.retain(|ix| lattice.level(ix) == level);
        let before: usize = per_level.iter().sum();
        let total = (before + due.len()) as u64;
        if let Some(max) = refine.max_points.filter(|&m| total > m) {
            stopped = Some(format!(
                "level {level} needs {} more points, past refine.max_points = {max} ({before} computed): {}",
                due.len(),
                kept(level)
            ));
            break;
        }
        if let Some((_, why)) = within.cost.as_ref().filter(|c| total > c.0) {
            stopped = Some(format!(
                "level {level} needs {} more points, {total} in all: {why}; {} (pass --force to go on)",
                due.len(),
                kept(level)
            ));
            break;
        }
        per_level.push(due.len());
        let todo: Vec<Vec<usize>> = due.drain(..).filter(|ix| !done.contains_key(ix)).collect();
        for part in todo.chunks(within.chunk.unwrap_or(usize::MAX).max(1)) {
            let models: Vec<Physical> =
                part.iter().map(|ix| model_at(grid, &lattice, ix)).collect();
            let rows: Vec<Vec<String>> = points_of(integrator, grid, &models)?
                .iter()
                .zip(part)
                .map(|(o, ix)| {
                    let mut r = row_at(grid, &lattice.coords(ix), o);
                    r.push(lattice.level(ix).to_string());
                    r.extend(ix.iter().map(|i| i.to_string()));
                    r
                })
                .collect();
            done_rows(&rows)?;
            done.extend(part.iter().cloned().zip(rows));
        }
        if level == refine.levels {
            break;
        }
        // Split the cells whose corners differ; their 3^d points are the next level's.
        let half = size / 2;
        let mut next = Vec::new();
        for c in &cells {
            let corners: Vec<String> = (0..1usize << d)
                .map(|bits| {
                    let mut ix = c.clone();
                    for (b, &k) in lattice.refined.iter().enumerate() {
                        ix[k] += size * ((bits >> b) & 1);
                    }
                    key_of(&refine.on, &done[&ix], &at)
                })
                .collect();
            if corners.iter().all(|k| *k == corners[0]) {
                continue;
            }
            split.insert((level, c.clone()));
            for m in 0..3usize.pow(d as u32) {
                let mut ix = c.clone();
                let mut r = m;
                for &k in &lattice.refined {
                    ix[k] += half * (r % 3);
                    r /= 3;
                }
                due.push(ix);
            }
            for bits in 0..1usize << d {
                let mut ix = c.clone();
                for (b, &k) in lattice.refined.iter().enumerate() {
                    ix[k] += half * ((bits >> b) & 1);
                }
                next.push(ix);
            }
        }
        cells = next;
        size = half;
    }
    // The points of the levels done (a resumed run may hold some of a level it stopped before).
    let levels = per_level.len() as u32;
    let mut points: Vec<(Vec<usize>, Vec<String>)> =
        done.into_iter().filter(|(ix, _)| lattice.level(ix) < levels).collect();
    points.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(Refined { header, points, per_level, stopped, split, lattice })
}

impl Refined {
    /// The long CSV: the scan's columns, then `level` and the finest-lattice index of every
    /// axis (`i_KEY`).
    pub fn table(&self) -> Table {
        Table {
            header: self.header.clone(),
            rows: self.points.iter().map(|p| p.1.clone()).collect(),
        }
    }

    /// The evaluated point that owns the finest-lattice point `index`: itself where it was
    /// evaluated, else the lower corner of the smallest cell holding it (a cell left whole has
    /// corners that agree in what the map refines on).
    pub fn owner(&self, index: &[usize]) -> Option<&[String]> {
        self.owner_of(index).map(|k| self.points[k].1.as_slice())
    }

    /// The `class` of the owner of `index`.
    pub fn class_at(&self, index: &[usize]) -> Option<&str> {
        let c = self.header.iter().position(|h| h == "class")?;
        self.owner(index).map(|r| r[c].as_str())
    }

    /// The finest lattice as a grid of its own and a table of it, one row per finest-lattice
    /// point in that grid's order: its axis values and, of `columns` (the long CSV's), its
    /// owner's cells. What `--heatmap` and `--png` of a refined map draw.
    pub fn fine_table(&self, grid: &Grid, columns_wanted: &[String]) -> (Grid, Table) {
        let fine = Grid { axes: self.lattice.fine.clone(), refine: None, ..grid.clone() };
        let picked: Vec<usize> = columns_wanted
            .iter()
            .filter_map(|c| self.header.iter().position(|h| h == c))
            .filter(|&k| k >= grid.axes.len())
            .collect();
        let cells: Vec<Vec<String>> = self
            .points
            .iter()
            .map(|(_, r)| picked.iter().map(|&k| r[k].clone()).collect())
            .collect();
        let mut header: Vec<String> = fine.axes.iter().map(|a| a.param.key().to_string()).collect();
        header.extend(picked.iter().map(|&k| self.header[k].clone()));
        let rows = (0..fine.len())
            .map(|i| {
                let mut k = i;
                let mut index = vec![0; fine.axes.len()];
                for (a, axis) in fine.axes.iter().enumerate().rev() {
                    index[a] = k % axis.steps;
                    k /= axis.steps;
                }
                let mut r: Vec<String> = fine
                    .axes
                    .iter()
                    .zip(self.lattice.coords(&index))
                    .map(|(a, v)| crate::output::axis_cell(a.param, v))
                    .collect();
                match self.owner_of(&index) {
                    Some(o) => r.extend(cells[o].iter().cloned()),
                    None => r.extend(picked.iter().map(|_| String::new())),
                }
                r
            })
            .collect();
        (fine, Table { header, rows })
    }

    /// What both edge tables start from: the cells to compare on, the axes that are not
    /// refined (one map per combination of their values) and the header of a table of pieces
    /// named `piece` (`curve`, `triangle`) over the refined axes.
    fn edge_maps<'g>(&self, grid: &'g Grid, piece: &str) -> Option<EdgeMaps<'g, '_>> {
        let refine = grid.refine.as_ref()?;
        let (_, column) = check(grid).ok()?;
        let find = |name: &str| self.header.iter().position(|h| h == name);
        let at = Cells {
            class: find("class")?,
            pattern: find("pattern")?,
            column: column.map(|c| grid.axes.len() + c),
        };
        let fine = &self.lattice.fine;
        let refined = &self.lattice.refined;
        let others: Vec<usize> = (0..fine.len()).filter(|k| !refined.contains(k)).collect();
        let mut header: Vec<String> =
            others.iter().map(|&k| fine[k].param.key().to_string()).collect();
        header.push(piece.into());
        header.extend(refined.iter().map(|&k| fine[k].param.key().to_string()));
        Some(EdgeMaps { on: &refine.on, at, others, header, fine })
    }

    /// The edge of a two-axis refined map as curves over its finest lattice (marching squares
    /// between cells whose owners differ in what the map refines on), one table row per curve
    /// point: the other axes' values, `curve`, the two refined axes' values (the midpoints of
    /// lattice sides, halfway between their values). None for three refined axes.
    pub fn edge_table(&self, grid: &Grid) -> Option<Table> {
        let [ra, ca] = self.lattice.refined[..] else { return None };
        let maps = self.edge_maps(grid, "curve")?;
        let (rows, cols) = (maps.fine[ra].steps, maps.fine[ca].steps);
        let (mut out, mut curve) = (Vec::new(), 0);
        for combo in 0..maps.combos() {
            let mut index = maps.index(combo);
            let mut names: HashMap<String, u32> = HashMap::new();
            let mut key = Vec::with_capacity(rows * cols);
            for i in 0..rows {
                for j in 0..cols {
                    (index[ra], index[ca]) = (i, j);
                    let name = self.owner(&index).map_or(String::new(), |r| maps.key(r));
                    let next = names.len() as u32;
                    key.push(*names.entry(name).or_insert(next));
                }
            }
            let fixed = maps.fixed(&index);
            for points in edge::curves(&key, rows, cols) {
                for (hi, hj) in points {
                    let mut r = fixed.clone();
                    r.push(curve.to_string());
                    r.push(crate::output::cell(maps.half(ra, hi)));
                    r.push(crate::output::cell(maps.half(ca, hj)));
                    out.push(r);
                }
                curve += 1;
            }
        }
        Some(Table { header: maps.header, rows: out })
    }

    /// The edge of a three-axis refined map as a surface over its finest lattice (marching
    /// tetrahedra): the boundary of the region of the kind most of the evaluated points carry
    /// (of the two kinds of a map such as synchronized and split, the surface between them),
    /// three rows per triangle: the other axes' values, `triangle`, the three refined axes'
    /// values at the triangle's corners (midpoints of lattice edges). None for two axes.
    pub fn surface_table(&self, grid: &Grid) -> Option<Table> {
        let [a0, a1, a2] = self.lattice.refined[..] else { return None };
        let maps = self.edge_maps(grid, "triangle")?;
        let mut counts: HashMap<String, usize> = HashMap::new();
        for (_, r) in &self.points {
            *counts.entry(maps.key(r)).or_default() += 1;
        }
        let most = counts.into_iter().max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))?.0;
        let axes = [a0, a1, a2];
        let n = axes.map(|k| maps.fine[k].steps);
        let (mut out, mut id) = (Vec::new(), 0);
        for combo in 0..maps.combos() {
            let mut index = maps.index(combo);
            let mut inside = Vec::with_capacity(n[0] * n[1] * n[2]);
            for i in 0..n[0] {
                for j in 0..n[1] {
                    for k in 0..n[2] {
                        (index[a0], index[a1], index[a2]) = (i, j, k);
                        let key = self.owner(&index).map(|r| maps.key(r));
                        inside.push(key.as_deref() == Some(most.as_str()));
                    }
                }
            }
            let fixed = maps.fixed(&index);
            for t in edge::triangles(&inside, n) {
                for p in t {
                    let mut r = fixed.clone();
                    r.push(id.to_string());
                    r.extend((0..3).map(|d| crate::output::cell(maps.half(axes[d], p[d]))));
                    out.push(r);
                }
                id += 1;
            }
        }
        Some(Table { header: maps.header, rows: out })
    }

    /// The position in `points` of the owner of `index` (see [`Refined::owner`]).
    fn owner_of(&self, index: &[usize]) -> Option<usize> {
        let find = |ix: &[usize]| self.points.binary_search_by(|p| p.0.as_slice().cmp(ix)).ok();
        if let Some(k) = find(index) {
            return Some(k);
        }
        let mut size = self.lattice.stride;
        let mut level = 0;
        loop {
            let mut corner = index.to_vec();
            for &k in &self.lattice.refined {
                let last = self.lattice.fine[k].steps - 1;
                corner[k] = (index[k] / size * size).min(last - size);
            }
            if size == 1 || !self.split.contains(&(level, corner.clone())) {
                return find(&corner);
            }
            size /= 2;
            level += 1;
        }
    }
}
