//! The JSON manifest beside each CSV: what was computed, how, on which device, and how long it
//! took. One typed [`Manifest`] for a scan, a shard and a merge (a merged manifest is a scan's,
//! with the runs of its shards in `shards`), read and written here only.

use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::{axis_cell, Output, Table};
use crate::atomic;
use crate::engine::backend::Device;
use crate::error::Error;
use crate::grid::{Grid, Param};
use crate::physics::model::params::mass_draw;

fn hex(digest: &[u8]) -> String {
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Hex SHA-256 of some bytes.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// Hex SHA-256 of a file's contents.
pub fn file_sha256(path: &Path) -> std::io::Result<String> {
    let mut f = File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let k = f.read(&mut buf)?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
    }
    Ok(hex(&h.finalize()))
}

/// The grid's fingerprint: SHA-256 of its resolved TOML (every default explicit).
pub fn fingerprint(grid: &Grid) -> String {
    sha256_hex(grid.resolved_toml().as_bytes())
}

/// What a scan (or a merge of shards) computed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The gyroscan version that wrote it.
    pub gyroscan: String,
    /// The grid file's name as given.
    pub grid: String,
    /// The resolved grid, every default written out: `scan --manifest` runs it again.
    pub grid_toml: String,
    pub grid_sha256: String,
    pub shard: ShardRecord,
    pub points: usize,
    /// The largest ring size.
    pub n: usize,
    pub diverged: usize,
    /// Bounded points that had not settled by the end of their transient (`settled = false`),
    /// and the warning that says how many and where.
    #[serde(default)]
    pub unsettled: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settle_warning: Option<String>,
    /// Under `transient = "shoot"`: how many points settled by Newton, how many integrated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settled_by: Option<SettledByCounts>,
    pub backend: DeviceRecord,
    pub sweep: String,
    pub seed: u64,
    pub realizations: u32,
    pub random_draws: RandomDraws,
    /// Rows kept from an unfinished run by `--resume`.
    pub resumed_rows: usize,
    pub chunk_points: usize,
    /// Ring-steps computed by this run (not those resumed).
    pub ring_steps: f64,
    pub seconds: f64,
    pub ring_steps_per_second: f64,
    /// Peak resident memory (Linux), the largest over the shards of a merge.
    pub peak_rss_bytes: Option<u64>,
    /// Device problems (retries, the switch to the CPU).
    pub warnings: Vec<String>,
    pub csv: String,
    pub csv_sha256: String,
    pub outputs: Vec<String>,
    /// For a merged manifest: the run of each shard, in grid order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub shards: Vec<ShardRun>,
    /// Rows of this CSV computed on different backends (a `--resume --allow-mixed` on another
    /// backend, adapter or precision): which rows came from which, in row order. Empty when
    /// every row came from `backend`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mixed: Vec<RowSource>,
    /// The format of the table `csv` names: "csv", or "parquet".
    #[serde(default = "csv_format", skip_serializing_if = "is_csv")]
    pub format: String,
}

fn csv_format() -> String {
    "csv".into()
}

fn is_csv(f: &str) -> bool {
    f == "csv"
}

/// What computed a run of rows: the backend, adapter and precision a resume must not mix
/// silently (threads and chunking do not change a byte, so they are left out).
/// The points of a `transient = "shoot"` scan by how they settled (the `settled_by` column).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SettledByCounts {
    pub shoot: usize,
    pub integrate: usize,
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Source {
    pub kind: String,
    pub precision: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adapter: Option<String>,
}

impl Source {
    pub fn of(device: &Device) -> Source {
        let r = DeviceRecord::from(device);
        Source { kind: r.kind, precision: r.precision, adapter: r.adapter }
    }
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match &self.adapter {
            Some(a) => write!(f, "{} {a} ({})", self.kind, self.precision),
            None => write!(f, "{} ({})", self.kind, self.precision),
        }
    }
}

/// Rows `rows[0]..rows[1]` of a shard's CSV (0-based, header not counted), computed on
/// `source`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RowSource {
    pub rows: [usize; 2],
    #[serde(flatten)]
    pub source: Source,
}

/// `--shard i/n` and the points it covers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardRecord {
    pub index: usize,
    pub count: usize,
    pub points: [usize; 2],
}

/// The device a run computed on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DeviceRecord {
    pub kind: String,
    pub precision: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threads: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adapter: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub api: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device_type: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub driver: Option<String>,
}

impl From<&Device> for DeviceRecord {
    fn from(d: &Device) -> DeviceRecord {
        match d {
            Device::Cpu { threads } => DeviceRecord {
                kind: "cpu".into(),
                precision: "f64".into(),
                threads: Some(*threads),
                adapter: None,
                api: None,
                device_type: None,
                driver: None,
            },
            Device::Gpu(info, precision) => DeviceRecord {
                kind: "gpu".into(),
                precision: precision.name().into(),
                threads: None,
                adapter: Some(info.name.clone()),
                api: Some(format!("{:?}", info.backend)),
                device_type: Some(format!("{:?}", info.device_type)),
                driver: Some(format!("{} {}", info.driver, info.driver_info)),
            },
        }
    }
}

/// How every random number of the scan can be drawn again (docs/robustness.md),
/// with the mass draws u_j of each realization listed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RandomDraws {
    pub realization_seed: String,
    pub masses: String,
    pub mass_u: Vec<Vec<f64>>,
    pub noise: String,
}

impl RandomDraws {
    pub fn of(grid: &Grid) -> RandomDraws {
        let n = grid.max_n();
        let mass_u = (0..grid.plan.realizations.max(1))
            .map(|r| {
                let seed = grid.plan.realization_seed(r);
                (0..n).map(|j| mass_draw(seed, j)).collect()
            })
            .collect();
        RandomDraws {
            realization_seed: "seed + r for realization r = 0..realizations-1".into(),
            masses: "m_j = mass * (1 + mass_spread * u_j), u_j = mass_u[r][j]".into(),
            mass_u,
            noise: "Threefry-2x32-20; ring key = threefry((point lo, point hi), (seed_r lo, seed_r hi ^ 0x6e6f6973)), point = row index; draw of step k, gyroscope j = threefry((k, j), key) -> Box-Muller".into(),
        }
    }
}

/// One shard's run, in a merged manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardRun {
    pub csv: String,
    pub shard: ShardRecord,
    pub backend: DeviceRecord,
    pub resumed_rows: usize,
    pub ring_steps: f64,
    pub seconds: f64,
    pub ring_steps_per_second: f64,
    pub warnings: Vec<String>,
    /// Its rows from different backends, if it was resumed on another one.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mixed: Vec<RowSource>,
}

impl Manifest {
    /// The key-value metadata of the scan's Parquet file: the resolved grid, and this manifest
    /// without what differs from run to run of the same grid (timings, memory, chunking,
    /// threads, resumed rows, the paths written), so that the same rows give the same bytes
    /// and the merge of shards the unsharded file's.
    pub fn metadata(&self) -> super::parquet::Metadata {
        let record = serde_json::json!({
            "gyroscan": self.gyroscan,
            "grid": self.grid,
            "grid_sha256": self.grid_sha256,
            "shard": self.shard,
            "points": self.points,
            "n": self.n,
            "diverged": self.diverged,
            "unsettled": self.unsettled,
            "backend": Source { kind: self.backend.kind.clone(), precision: self.backend.precision.clone(), adapter: self.backend.adapter.clone() },
            "mixed": self.mixed,
            "sweep": self.sweep,
            "seed": self.seed,
            "realizations": self.realizations,
            "random_draws": self.random_draws,
        });
        vec![
            ("gyroscan.grid_toml".into(), self.grid_toml.clone()),
            ("gyroscan.record".into(), record.to_string()),
        ]
    }

    /// `scan.csv` → `scan.json`.
    pub fn path_for(long_path: &Path) -> PathBuf {
        long_path.with_extension("json")
    }

    /// The manifest at `path`; the error says what is wrong with the file.
    pub fn read(path: &Path) -> Result<Manifest, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read it ({e})"))?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| format!("not JSON ({e})"))?;
        serde_json::from_value(value)
            .map_err(|e| format!("not the manifest of a gyroscan scan ({e})"))
    }

    /// The manifest of the whole grid from the manifests of its shards (in grid order), whose
    /// CSVs were joined into `csv` with checksum `csv_sha256`: the first shard's record with
    /// the totals of all, and each shard's run in `shards`.
    pub fn merged(parts: &[(PathBuf, Manifest)], csv: &Path, csv_sha256: String) -> Manifest {
        let first = &parts[0].1;
        let points = parts.last().map_or(0, |p| p.1.shard.points[1]);
        let sum = |f: fn(&Manifest) -> f64| parts.iter().map(|p| f(&p.1)).sum::<f64>();
        let (ring_steps, seconds) = (sum(|m| m.ring_steps), sum(|m| m.seconds));
        Manifest {
            shard: ShardRecord { index: 0, count: 1, points: [0, points] },
            points,
            diverged: parts.iter().map(|p| p.1.diverged).sum(),
            unsettled: parts.iter().map(|p| p.1.unsettled).sum(),
            settle_warning: None,
            settled_by: parts.iter().try_fold(SettledByCounts::default(), |a, p| {
                p.1.settled_by.map(|b| SettledByCounts {
                    shoot: a.shoot + b.shoot,
                    integrate: a.integrate + b.integrate,
                })
            }),
            resumed_rows: parts.iter().map(|p| p.1.resumed_rows).sum(),
            ring_steps,
            seconds,
            ring_steps_per_second: ring_steps / seconds.max(1e-9),
            peak_rss_bytes: parts.iter().filter_map(|p| p.1.peak_rss_bytes).max(),
            warnings: parts.iter().flat_map(|p| p.1.warnings.iter().cloned()).collect(),
            csv: csv.display().to_string(),
            csv_sha256,
            outputs: vec![csv.display().to_string()],
            mixed: Vec::new(),
            format: first.format.clone(),
            shards: parts
                .iter()
                .map(|(path, m)| ShardRun {
                    csv: path.display().to_string(),
                    shard: m.shard,
                    backend: m.backend.clone(),
                    resumed_rows: m.resumed_rows,
                    ring_steps: m.ring_steps,
                    seconds: m.seconds,
                    ring_steps_per_second: m.ring_steps_per_second,
                    warnings: m.warnings.clone(),
                    mixed: m.mixed.clone(),
                })
                .collect(),
            ..first.clone()
        }
    }

    /// Pretty JSON and a newline.
    pub fn write_to(&self, w: &mut dyn Write) -> std::io::Result<()> {
        serde_json::to_writer_pretty(&mut *w, self)?;
        writeln!(w)
    }

    /// Write it to `path` atomically.
    pub fn write(&self, path: &Path) -> Result<(), Error> {
        atomic::write_file(path, |w| self.write_to(w))
    }
}

/// A manifest as one of a scan's outputs, written with its heatmaps.
pub struct ManifestFile {
    pub path: PathBuf,
    pub manifest: Manifest,
}

impl Output for ManifestFile {
    fn path(&self) -> &Path {
        &self.path
    }

    fn write(&self, _grid: &Grid, _table: &Table, w: &mut dyn Write) -> std::io::Result<()> {
        self.manifest.write_to(w)
    }
}

/// What the CSV of `boundary`, `response` or `equilibria` was computed from, in the JSON beside
/// it (same name, `.json`): the command, the grid, and the value of every model parameter it
/// holds fixed, so that an overlay can be matched to the map it is drawn on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub gyroscan: String,
    /// `boundary`, `response` or `equilibria`.
    pub command: String,
    /// The grid file's name as given, its resolved text and checksum (none for `equilibria`,
    /// which takes its parameters from flags).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid_toml: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid_sha256: Option<String>,
    /// Every model parameter that no row varies, by its grid key, as its CSV cell (the
    /// topology's name for `coupling`).
    pub fixed: std::collections::BTreeMap<String, String>,
    /// The parameter columns of the CSV, which vary over its rows.
    pub varying: Vec<String>,
    pub csv: String,
    /// What else the command reports (for `continue`: how each branch ended).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

impl Provenance {
    /// The key-value metadata of its table as a Parquet file: the resolved grid and this
    /// record as JSON.
    pub fn metadata(&self) -> super::parquet::Metadata {
        let mut m: super::parquet::Metadata =
            self.grid_toml.iter().map(|t| ("gyroscan.grid_toml".to_string(), t.clone())).collect();
        m.push(("gyroscan.record".into(), serde_json::to_string(self).expect("serializable")));
        m
    }

    /// The record of `command`'s CSV `csv` from `grid` (named `name`): its fixed parameters are
    /// those without an axis, but for `output` (the parameter the command solves for, such as
    /// `lambda` of `boundary`, whose axis is a search range).
    pub fn of_grid(command: &str, name: &str, grid: &Grid, csv: &Path, output: &[Param]) -> Self {
        let swept: Vec<Param> = grid.axes.iter().map(|a| a.param).collect();
        let fixed = Param::ALL
            .into_iter()
            .filter(|p| !swept.contains(p) && !output.contains(p))
            .map(|p| (p.key().to_string(), axis_cell(p, p.get(&grid.base))))
            .collect();
        let varying = grid
            .axes
            .iter()
            .filter(|a| !output.contains(&a.param))
            .map(|a| a.param.key().to_string())
            .collect();
        let text = grid.resolved_toml();
        Provenance {
            gyroscan: env!("CARGO_PKG_VERSION").to_string(),
            command: command.to_string(),
            grid: Some(name.to_string()),
            grid_sha256: Some(sha256_hex(text.as_bytes())),
            grid_toml: Some(text),
            fixed,
            varying,
            csv: csv.display().to_string(),
            notes: Vec::new(),
        }
    }

    /// Pretty JSON and a newline.
    pub fn write_to(&self, w: &mut dyn Write) -> std::io::Result<()> {
        serde_json::to_writer_pretty(&mut *w, self)?;
        writeln!(w)
    }
}

impl Output for (PathBuf, Provenance) {
    fn path(&self) -> &Path {
        &self.0
    }

    fn write(&self, _grid: &Grid, _table: &Table, w: &mut dyn Write) -> std::io::Result<()> {
        self.1.write_to(w)
    }
}

/// The model parameters that the CSV at `csv` holds at one value and has no column for, read
/// from the JSON beside it (a scan's manifest or a [`Provenance`]) as (key, value); `None`
/// where there is no such file. Where the file is there but unreadable, the error says why.
pub fn fixed_beside(csv: &Path) -> Result<Option<Vec<(Param, f64)>>, String> {
    let path = Manifest::path_for(csv);
    if !path.exists() {
        return Ok(None);
    }
    let name = path.display();
    let text = std::fs::read_to_string(&path).map_err(|e| format!("cannot read {name} ({e})"))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("{name} is not JSON ({e})"))?;
    if let Ok(p) = serde_json::from_value::<Provenance>(value.clone()) {
        let mut fixed = Vec::new();
        for (key, cell) in &p.fixed {
            let param = Param::from_key(key)
                .ok_or_else(|| format!("{name}: `{key}` is not a model parameter"))?;
            let v = match param {
                Param::Coupling => crate::physics::model::Coupling::from_name(cell)
                    .and_then(|c| crate::physics::model::Coupling::ALL.iter().position(|&a| a == c))
                    .map(|i| i as f64),
                _ => cell.parse().ok(),
            };
            fixed.push((param, v.ok_or_else(|| format!("{name}: `{cell}` for {key}"))?));
        }
        return Ok(Some(fixed));
    }
    let m: Manifest = serde_json::from_value(value).map_err(|e| {
        format!("{name} is neither a scan manifest nor a gyroscan provenance ({e})")
    })?;
    let grid = Grid::from_toml(&m.grid_toml).map_err(|e| format!("{name}: its grid: {e}"))?;
    Ok(Some(fixed_of_grid(&grid)))
}

/// The model parameters of `grid` that no axis sweeps, with their values.
pub fn fixed_of_grid(grid: &Grid) -> Vec<(Param, f64)> {
    let swept: Vec<Param> = grid.axes.iter().map(|a| a.param).collect();
    Param::ALL.into_iter().filter(|p| !swept.contains(p)).map(|p| (p, p.get(&grid.base))).collect()
}
