//! What the commands compute beyond a scan's rows: the pitchfork locus (`boundary`), branches
//! of periodic orbits (`continuation`), the averaged theory (`response`, `equilibria`),
//! self-refining maps (`refine`), the GPU against the CPU (`validate`), one point's waveforms
//! (`trace`). Each is a library call; `cli` prints.

pub mod boundary;
pub mod continuation;
pub mod equilibria;
pub mod refine;
pub mod response;
pub mod trace;
pub mod validate;
