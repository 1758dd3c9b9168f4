//! `gyroscan bench`: ring-steps per second of every backend here on the fixed workload, as
//! text or (`--json`) one JSON document for scripts such as `benches/device_check.sh`.

use super::BenchArgs;
use crate::engine::backend::cpu::CpuBackend;
use crate::engine::backend::Integrator;
use crate::engine::bench::{bench_grid, time};
use crate::error::Error;
use crate::output::manifest::DeviceRecord;

pub fn run(mut args: BenchArgs) -> Result<(), Error> {
    if let Some(out) = &args.out {
        super::check_outputs(&[out])?;
        args.json = true;
    }
    let mut backends: Vec<Box<dyn Integrator>> = Vec::new();
    if !args.no_cpu {
        backends.push(Box::new(CpuBackend::new(args.adapter.threads())?));
    }
    let mut skipped = Vec::new();
    match args.adapter.open_gpu() {
        Ok(g) => {
            g.set_batches_in_flight(args.in_flight as usize);
            backends.push(Box::new(g))
        }
        Err(e) if args.json => skipped.push(format!("gpu: {e}")),
        Err(e) => println!("gpu: not benchmarked: {e}"),
    }
    let ns: Vec<usize> = match args.ns.is_empty() {
        true => vec![3, 8],
        false => args.ns.iter().map(|&n| n as usize).collect(),
    };
    let workload = format!(
        "{} rings x {} periods x 64 steps (N = {}, observables over half)",
        args.rings,
        args.periods,
        ns.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(", ")
    );
    if !args.json {
        println!("workload: {workload}");
    }
    let mut runs = Vec::new();
    for b in &backends {
        for &n in &ns {
            let t = time(b.as_ref(), &bench_grid(n, args.rings, args.periods))?;
            if args.json {
                runs.push(serde_json::json!({
                    "device": DeviceRecord::from(&b.device()),
                    "describe": b.describe(),
                    "n": n,
                    "rings": args.rings,
                    "periods": args.periods,
                    "steps_per_period": 64,
                    "ring_steps": t.ring_steps,
                    "seconds": t.seconds,
                    "ring_steps_per_second": t.rate(),
                    "gyroscope_steps_per_second": t.rate() * n as f64,
                    // `seconds` is the wall time of the whole pipeline; of it, the compute
                    // passes (timestamp queries, where the adapter has them) and the rest:
                    // uploads, read-backs and the host's work on the observables.
                    "kernel_seconds": t.kernel_seconds,
                    "gpu_batches_in_flight": (b.device().kind() == "gpu").then_some(args.in_flight),
                    "other_seconds": t.kernel_seconds.map(|k| t.seconds - k),
                }));
            } else {
                let kernel = t.kernel_seconds.map_or(String::new(), |k| {
                    format!(
                        ", {k:.3} s of it in compute passes ({:.3e} ring-steps/s)",
                        t.ring_steps / k
                    )
                });
                println!(
                    "{:<4} N = {n}: {:.3e} ring-steps/s  ({:.3} s{kernel})  on {}",
                    b.device().kind(),
                    t.rate(),
                    t.seconds,
                    b.describe()
                );
            }
        }
    }
    if args.json {
        let doc = serde_json::json!({
            "gyroscan": env!("CARGO_PKG_VERSION"),
            "workload": workload,
            "runs": runs,
            "not_benchmarked": skipped,
        });
        let text = serde_json::to_string_pretty(&doc).expect("serializable");
        match &args.out {
            Some(out) => crate::atomic::write_file(out, |w| writeln!(w, "{text}"))?,
            None => println!("{text}"),
        }
    }
    Ok(())
}
