//! The integration tests, one binary (cargo's and ripgrep's layout): one link against wgpu
//! instead of one per file. Each module is one topic; `cargo test --release --test suite NAME`
//! runs the tests whose path contains NAME (`shoot::`, `gpu::`, a test's name).

mod common;

mod boundary;
mod classes;
mod cli;
mod continuation;
mod divergence;
mod docs;
mod ensembles;
mod fuzz;
mod gpu;
mod gpu_f64;
mod long_runs;
mod mismatch;
mod parquet;
mod physics;
mod pinned;
mod plot;
mod refine;
mod response;
mod resume;
mod shoot;
mod sweep;
mod trace;
mod transient;
