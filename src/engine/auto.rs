//! `--backend auto`: the GPU adapter or the CPU, whichever a short measured run says is faster
//! for the grid's rings ([`bench::calibrate`] on each, per ring size), the rates cached per
//! device and driver so that the choice is measured once and then stays the same.
//!
//! Each rate (ring-steps/s of the calibration workload for one ring size, noisy or not) is
//! kept in `rates.json` in the cache directory (`GYROSCAN_CACHE_DIR`, else
//! `$XDG_CACHE_HOME/gyroscan`, else `~/.cache/gyroscan`) under a key that names what it was
//! measured on: the adapter's name, API, driver, driver version and precision, or the CPU's
//! model and thread count, and gyroscan's version. A new driver, CPU count or gyroscan is a
//! new key, so it is measured again. A cache that cannot be read is measured over and
//! rewritten; one that cannot be written leaves the rates measured for this run only (the
//! note says so). The grid's estimated time on each backend is Σ over its ring sizes of
//! 1 / rate (the sizes weighted alike); ties go to the CPU (f64).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::engine::backend::cpu::CpuBackend;
use crate::engine::backend::fallback::Fallback;
use crate::engine::backend::gpu::GpuBackend;
use crate::engine::backend::{Device, Integrator};
use crate::engine::bench;
use crate::error::Error;
use crate::grid::Grid;

/// Where the measured rates live: `GYROSCAN_CACHE_DIR`, `$XDG_CACHE_HOME/gyroscan` or
/// `~/.cache/gyroscan`, the file `rates.json` in it; `None` without any of these.
pub fn cache_path() -> Option<PathBuf> {
    let var = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    let dir = var("GYROSCAN_CACHE_DIR")
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("gyroscan")))
        .or_else(|| var("HOME").map(|h| h.join(".cache").join("gyroscan")))?;
    Some(dir.join("rates.json"))
}

/// The cache key of a backend's rate for rings of `n` (noisy or not): the device as
/// measured (see the module docs).
pub fn key(device: &Device, n: usize, noisy: bool) -> String {
    let what = match device {
        Device::Cpu { threads } => format!("cpu {} | {threads} threads", cpu_model()),
        Device::Gpu(info, precision) => format!(
            "gpu {} | {:?} | {} {} | {precision:?}",
            info.name, info.backend, info.driver, info.driver_info
        ),
    };
    let noise = if noisy { " | noisy" } else { "" };
    format!("{what} | N = {n}{noise} | gyroscan {}", env!("CARGO_PKG_VERSION"))
}

/// The CPU's model name (Linux's /proc/cpuinfo), else the architecture.
fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}

/// The rates of one ring size, ring-steps/s.
#[derive(Clone, Debug, PartialEq)]
pub struct Rates {
    pub n: usize,
    pub gpu: f64,
    pub cpu: f64,
}

/// What `auto` measured or found, and what it chose.
#[derive(Clone, Debug)]
pub struct Verdict {
    pub gpu: bool,
    pub rates: Vec<Rates>,
    /// How many of the rates were measured by this run (the rest came from the cache).
    pub measured: usize,
    pub cache: Option<PathBuf>,
    /// Why the measured rates could not be kept, if they could not.
    pub unsaved: Option<String>,
}

impl Verdict {
    /// The line `auto` says: the rates, where they came from, the choice.
    pub fn describe(&self, gpu: &str, cpu: &str) -> String {
        let rates: Vec<String> = self
            .rates
            .iter()
            .map(|r| format!("N = {}: GPU {:.2e}, CPU {:.2e}", r.n, r.gpu, r.cpu))
            .collect();
        let source = match (self.measured, &self.cache, &self.unsaved) {
            (0, Some(p), _) => format!("measured before, cached in {}", p.display()),
            (_, _, Some(why)) => format!("measured now, not cached: {why}"),
            (_, Some(p), None) => format!("measured now, cached in {}", p.display()),
            (_, None, None) => "measured now, not cached: no cache directory".to_string(),
        };
        let chosen =
            if self.gpu { format!("computing on {gpu}") } else { format!("computing on {cpu}") };
        format!("auto: ring-steps/s, {} ({source}); {chosen}", rates.join("; "))
    }
}

/// The cached rates, an empty table where the file is missing or unreadable.
fn read(path: Option<&PathBuf>) -> BTreeMap<String, f64> {
    path.and_then(|p| std::fs::read_to_string(p).ok())
        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
        .and_then(|v| v.get("ring_steps_per_second").cloned())
        .and_then(|v| serde_json::from_value::<BTreeMap<String, f64>>(v).ok())
        .unwrap_or_default()
}

fn write(path: &Path, rates: &BTreeMap<String, f64>) -> Result<(), String> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let v = serde_json::json!({
        "about": "ring-steps/s measured by gyroscan's --backend auto (bench::calibrate), per device, driver and ring size; delete this file to measure again",
        "ring_steps_per_second": rates,
    });
    crate::atomic::write_file(path, |w| {
        writeln!(w, "{}", serde_json::to_string_pretty(&v).expect("a map of numbers"))
    })
    .map_err(|e| e.to_string())
}

/// Measure or look up the rates of `gpu` and `cpu` for `grid`'s ring sizes, and choose.
pub fn judge(gpu: &GpuBackend, cpu: &CpuBackend, grid: &Grid) -> Result<Verdict, Error> {
    let path = cache_path();
    let mut cached = read(path.as_ref());
    let noisy = grid.has_noise();
    let mut measured = 0;
    let mut rates = Vec::new();
    for n in grid.ring_sizes() {
        let mut rate = |b: &dyn Integrator| -> Result<f64, Error> {
            let k = key(&b.device(), n, noisy);
            if let Some(&r) = cached.get(&k).filter(|r| r.is_finite() && **r > 0.0) {
                return Ok(r);
            }
            let r = bench::calibrate(b, n, noisy)?;
            measured += 1;
            cached.insert(k, r);
            Ok(r)
        };
        let (g, c) = (rate(gpu)?, rate(cpu)?);
        rates.push(Rates { n, gpu: g, cpu: c });
    }
    let unsaved = match (&path, measured) {
        (Some(p), m) if m > 0 => write(p, &cached).err(),
        _ => None,
    };
    let time = |f: fn(&Rates) -> f64| rates.iter().map(|r| 1.0 / f(r)).sum::<f64>();
    let on_gpu = time(|r| r.gpu) < time(|r| r.cpu);
    Ok(Verdict { gpu: on_gpu, rates, measured, cache: path, unsaved })
}

/// `--backend auto` for `grid`: the GPU adapter (named, or the best one) when `judge` finds it
/// faster, with the CPU behind it ([`Fallback`]), else the CPU; and what to say about it. A
/// named adapter is taken without measuring; without any adapter the CPU, saying why.
pub fn open(
    adapter: Option<&str>,
    threads: usize,
    precision: crate::engine::backend::gpu::Precision,
    grid: &Grid,
) -> Result<(Box<dyn Integrator>, Option<String>), Error> {
    let cpu = CpuBackend::new(threads)?;
    let gpu = match GpuBackend::new_in(adapter, precision) {
        Ok(g) => g,
        Err(e) if adapter.is_some() => return Err(e),
        Err(e) => return Ok((Box::new(cpu), Some(format!("{e}; computing on the CPU")))),
    };
    if adapter.is_some() {
        return Ok((Box::new(Fallback::new(gpu, cpu)), None));
    }
    let verdict = judge(&gpu, &cpu, grid)?;
    let note = verdict.describe(&gpu.describe(), &cpu.describe());
    Ok(if verdict.gpu {
        (Box::new(Fallback::new(gpu, cpu)), Some(note))
    } else {
        (Box::new(cpu), Some(note))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_name_the_device_the_size_and_the_noise() {
        let cpu = key(&Device::Cpu { threads: 2 }, 8, false);
        assert!(cpu.starts_with("cpu ") && cpu.contains("2 threads | N = 8 | gyroscan "));
        assert_ne!(cpu, key(&Device::Cpu { threads: 4 }, 8, false));
        assert_ne!(cpu, key(&Device::Cpu { threads: 2 }, 8, true));
        assert_ne!(cpu, key(&Device::Cpu { threads: 2 }, 3, false));
    }

    #[test]
    fn a_missing_or_broken_cache_reads_as_empty_and_rates_round_trip() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("sub").join("rates.json");
        assert!(read(Some(&p)).is_empty());
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, "{ not json").unwrap();
        assert!(read(Some(&p)).is_empty());
        let rates = BTreeMap::from([("a".to_string(), 1.5e8), ("b".to_string(), 3.0)]);
        write(&p, &rates).unwrap();
        assert_eq!(read(Some(&p)), rates);
    }
}
