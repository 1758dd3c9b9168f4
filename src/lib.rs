//! gyroscan: maps where a ring of coupled vibratory gyroscopes synchronizes.
//!
//! The crate is in layers, each a folder of `src/` that uses only the ones listed before it
//! (`python3 ../shared/tools/module_graph.py src` finds no import cycle); docs/architecture.md
//! walks one grid point through them:
//!
//! - [`error`] and [`atomic`]: the errors every layer returns (with their exit codes), and
//!   files written whole or not at all.
//! - [`physics`]: the ring (eq. 2 and 8: parameters, right-hand side, RK4, noise), the run plan,
//!   the scalar reference integration of one ring, settling, the monodromy and its
//!   multipliers, what is measured of a run (running sums → observables), the classes.
//! - [`grid`]: the grid file: parsing, validation ("did you mean"), the points of its axes.
//! - [`engine`]: the backends that integrate batches of rings (CPU lanes, WGSL through wgpu,
//!   the fallback between them), their speed and the choice between them, the pipeline from
//!   grid points to rows, and periodic orbits by Newton (`transient = "shoot"`).
//! - [`output`]: CSV, Parquet, the manifest, pictures; a scan in chunks (partial file,
//!   resume, shards) and the merge of shards.
//! - [`analyses`]: what the other commands compute: the pitchfork locus, branches of orbits,
//!   the averaged theory, self-refining maps, GPU-vs-CPU validation, traces.
//! - [`cli`]: the command line (arguments → a library call → a summary on stderr).
//!
//! A scan's data flow: grid file (TOML) → [`grid::Grid`] → points → [`engine::evaluate`] →
//! a backend integrates the rings ([`engine::backend`]) → observables per point
//! ([`physics::observables`]) and classes ([`physics::classify`]) → rows → [`output`] (CSV or
//! Parquet, heatmaps, pictures, the manifest), chunk by chunk ([`output::scan`]).

pub mod analyses;
pub mod atomic;
pub mod cli;
pub mod engine;
pub mod error;
pub mod grid;
pub mod output;
pub mod physics;
