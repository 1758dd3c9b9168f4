//! `gyroscan merge`: the shards of one grid (CSV or Parquet) into the table of the whole.

use super::{check_outputs, record_path, MergeArgs};
use crate::atomic::same_file;
use crate::error::Error;

pub fn run(args: MergeArgs) -> Result<(), Error> {
    if let Some(s) = args.shards.iter().find(|s| same_file(s, &args.out)) {
        return Err(Error::Usage(format!(
            "merge: --out {} is the shard {}; choose another path",
            args.out.display(),
            s.display()
        )));
    }
    let manifest = record_path(&args.out)?;
    check_outputs(&[&args.out, &manifest])?;
    let (format, out) = args.format.resolve(Some(&args.out), |_| args.out.clone())?;
    let merged = crate::output::merge::merge(&args.shards, &out, format)?;
    if !args.quiet {
        eprintln!(
            "gyroscan: merged {} shards, {} points: wrote {} and {}",
            merged.shards,
            merged.points,
            out.display(),
            merged.manifest.display()
        );
    }
    Ok(())
}
