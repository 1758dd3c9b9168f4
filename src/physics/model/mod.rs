//! The gyroscope ring: parameters, right-hand side and RK4, generic over `f32`/`f64`.

pub mod noise;
pub mod params;
pub mod random;
pub mod real;
pub mod ring;
pub mod rk4;

pub use noise::Noise;
pub use params::{Coupling, Physical, RingParams, Scales};
pub use real::Real;
pub use rk4::{DriveTable, Rk4};
