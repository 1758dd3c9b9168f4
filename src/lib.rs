//! gyroscan: maps where a ring of coupled vibratory gyroscopes synchronizes.
//!
//! Data flow: grid spec (TOML) → parameter points → backend integrates → observables per point
//! → writers (CSV).

pub mod auto;
pub mod backend;
pub mod bench;
pub mod boundary;
pub mod classify;
pub mod cli;
pub mod continuation;
pub mod eigen;
pub mod equilibria;
pub mod error;
pub mod evaluate;
pub mod floquet;
pub mod grid;
pub mod integrate;
pub mod merge;
pub mod model;
pub mod observables;
pub mod orbit;
pub mod output;
pub mod plan;
pub mod refine;
pub mod response;
pub mod scan;
pub mod settle;
mod simd;
pub mod trace;
pub mod validate;
