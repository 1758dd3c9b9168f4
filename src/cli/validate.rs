//! `gyroscan validate`: grid points on the GPU (f32 or f64) against the CPU reference (f64).

use super::{check_outputs, read_grid, ValidateArgs};
use crate::analyses::validate::{compare_backends, sample, Report, DEFAULT_SAMPLE};
use crate::engine::backend::Integrator;
use crate::error::Error;
use crate::output::manifest::DeviceRecord;

pub fn run(args: ValidateArgs) -> Result<(), Error> {
    let (name, grid) = read_grid(args.grid.as_deref())?;
    if let Some(out) = &args.out {
        check_outputs(&[out])?;
    }
    let k = args.sample.map(|k| k as usize).unwrap_or(DEFAULT_SAMPLE);
    let index = sample(grid.len(), k);
    let gpu = args.adapter.open_gpu()?;
    eprintln!(
        "gyroscan validate: grid {name}: {} of {} points on {} against the cpu (f64)",
        index.len(),
        grid.len(),
        gpu.describe()
    );
    let report = compare_backends(&grid, &gpu, args.adapter.threads(), &index)?;
    print!("{}", report.render());
    if let Some(out) = &args.out {
        let doc = json(&report, &gpu, grid.len());
        let text = serde_json::to_string_pretty(&doc).expect("serializable");
        crate::atomic::write_file(out, |w| writeln!(w, "{text}"))?;
    }
    if report.passed() {
        println!("validate: PASS");
        Ok(())
    } else {
        Err(Error::Backend("validate: FAIL: the GPU rows are outside the tolerances".into()))
    }
}

/// `--out`: the report as one JSON document. Deviations that the grid does not compute (the
/// Floquet multiplier without `floquet = true`) and tolerances not held are null.
fn json(r: &Report, gpu: &dyn Integrator, grid_points: usize) -> serde_json::Value {
    let t = &r.tolerances;
    serde_json::json!({
        "gyroscan": env!("CARGO_PKG_VERSION"),
        "device": DeviceRecord::from(&gpu.device()),
        "describe": gpu.describe(),
        "grid_points": grid_points,
        "points": r.points,
        "passed": r.passed(),
        "amplitude": r.amp,
        "phase": r.phase,
        "means_rms": r.mean_rms,
        "means": r.mean,
        "floquet": r.floquet,
        "tolerances": {
            "amplitude": t.amp,
            "phase": t.phase,
            "means_rms": t.mean,
            "means": t.exact_classes.then_some(t.mean),
            "classes": t.exact_classes,
            "floquet": t.floquet,
        },
        "unsettled": r.unsettled,
        "classes_differ": r.classes,
        "verdicts_differ": r.verdicts,
        "diverged_on_one": r.statuses,
        "off_orbit": r.off_orbit,
    })
}
