//! Nothing to build. This script exists for its build-dependency: `syn` with the features that
//! PyO3's macros turn on (Cargo.toml, `[build-dependencies]`), so that the engine compiled by
//! `cargo build --release` is the one the Python package (python/) links, not a second build.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
}
