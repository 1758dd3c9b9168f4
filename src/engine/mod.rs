//! The engine: the backends that integrate batches of rings (CPU lanes, the GPU through wgpu,
//! the fallback between them), their measured speed (`bench`) and the choice of one (`auto`),
//! the pipeline that turns grid points into rows (`evaluate`), and periodic orbits by Newton
//! (`orbit`: the shoot, the orbit condition `continue` corrects, the synchronized orbit).

pub mod auto;
pub mod backend;
pub mod bench;
pub mod evaluate;
pub mod orbit;
