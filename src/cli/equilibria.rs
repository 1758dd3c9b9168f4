//! `gyroscan equilibria`: every mean-value equilibrium of a ring (eq. B2a), to stdout or a CSV.

use super::EquilibriaArgs;
use crate::atomic;
use crate::error::Error;
use crate::output::cell;
use crate::output::csv::write_table;
use crate::output::manifest::Provenance;
use crate::output::Format;
use std::path::PathBuf;

pub fn run(args: EquilibriaArgs) -> Result<(), Error> {
    for (key, v) in
        [("--stiffness", args.stiffness), ("--cubic", args.cubic), ("--lambda", args.lambda)]
    {
        if !v.is_finite() {
            return Err(Error::Usage(format!("{key} must be a finite number, got {v}")));
        }
    }
    if args.cubic == 0.0 {
        return Err(Error::Usage(
            "--cubic must not be 0 (the equilibria of a linear ring are a subspace)".into(),
        ));
    }
    let n = args.n as usize;
    let found = crate::analyses::equilibria::solve(n, args.stiffness, args.cubic, args.lambda);
    let table = crate::analyses::equilibria::table(n, &found);
    let (format, _) = args.format.resolve(args.out.as_deref(), |_| PathBuf::new())?;
    match &args.out {
        None if format == Format::Parquet => Err(Error::Usage(
            "--format parquet needs --out FILE.parquet (a Parquet file is not written to stdout)"
                .into(),
        )),
        None => write_table(&table, &mut std::io::stdout().lock()).map_err(|source| Error::Io {
            what: "cannot write",
            path: "stdout".into(),
            source,
        }),
        Some(path) => {
            // The equilibria depend on N, κ, μ and λ only (eq. B2a): those are its record.
            let record = super::record_path(path)?;
            super::check_outputs(&[path, &record])?;
            let fixed = [
                ("n", n.to_string()),
                ("stiffness", cell(args.stiffness)),
                ("cubic", cell(args.cubic)),
                ("lambda", cell(args.lambda)),
            ];
            let provenance = Provenance {
                gyroscan: env!("CARGO_PKG_VERSION").to_string(),
                command: "equilibria".into(),
                grid: None,
                grid_toml: None,
                grid_sha256: None,
                fixed: fixed.into_iter().map(|(k, v)| (k.to_string(), v)).collect(),
                varying: Vec::new(),
                csv: path.display().to_string(),
                notes: Vec::new(),
            };
            let mut staged = atomic::Staged::new();
            staged.write(path, |w| match format {
                Format::Csv => write_table(&table, w),
                Format::Parquet => {
                    crate::output::parquet::write_table(&table, &provenance.metadata(), w)
                }
            })?;
            staged.write(&record, |w| provenance.write_to(w))?;
            staged.commit()
        }
    }
}
