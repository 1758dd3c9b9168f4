//! `gyroscan equilibria`: every mean-value equilibrium of a ring (eq. B2a), to stdout or a CSV.

use super::EquilibriaArgs;
use crate::error::Error;
use crate::output::atomic;
use crate::output::csv::write_table;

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
    let found = crate::equilibria::solve(n, args.stiffness, args.cubic, args.lambda);
    let table = crate::equilibria::table(n, &found);
    match &args.out {
        None => write_table(&table, &mut std::io::stdout().lock()).map_err(|source| Error::Io {
            what: "cannot write",
            path: "stdout".into(),
            source,
        }),
        Some(path) => atomic::write_file(path, |w| write_table(&table, w)),
    }
}
