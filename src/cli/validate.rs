//! `gyroscan validate`: grid points on the GPU (f32 or f64) against the CPU reference (f64).

use super::{read_grid, ValidateArgs};
use crate::analyses::validate::{compare_backends, sample, DEFAULT_SAMPLE};
use crate::engine::backend::Integrator;
use crate::error::Error;

pub fn run(args: ValidateArgs) -> Result<(), Error> {
    let (name, grid) = read_grid(args.grid.as_deref())?;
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
    if report.passed() {
        println!("validate: PASS");
        Ok(())
    } else {
        Err(Error::Backend("validate: FAIL: the GPU rows are outside the tolerances".into()))
    }
}
