//! The physics of the ring and its reference numerics: the model (eq. 2 and 8), the run plan,
//! the scalar integration of one ring, when it has settled, the monodromy and its multipliers,
//! what is measured of a run, and how a steady state is classified. Nothing here knows of grid
//! files, backends or outputs.

pub mod classify;
pub mod eigen;
pub mod floquet;
pub mod integrate;
pub mod model;
pub mod observables;
pub mod plan;
pub mod settle;
pub(crate) mod simd;
