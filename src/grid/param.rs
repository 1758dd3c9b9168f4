//! The model parameters a grid may fix in `[model]` or sweep in `[axes]`.

use crate::physics::model::{Coupling, Physical};

/// A model parameter, named as in the grid file and the CSV header. Every one is held as an
/// f64 on an axis: the ring size `n` as an integer, `coupling` as 0 (bidirectional) or 1
/// (unidirectional).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Param {
    N,
    Coupling,
    Mass,
    MassSpread,
    Damping,
    Stiffness,
    Cubic,
    DriveFrequency,
    AD,
    Lambda,
    OmegaZ,
    NoiseD,
    TauC,
}

/// Which values a parameter may take.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Domain {
    /// An integer from 2 to [`super::MAX_N`].
    RingSize,
    /// 0 or 1, written as the topology's name.
    Topology,
    Positive,
    /// [0, 1): a relative spread that keeps every mass positive.
    Fraction,
    NonNegative,
    Any,
}

impl Param {
    pub const ALL: [Param; 13] = [
        Param::N,
        Param::Coupling,
        Param::Mass,
        Param::MassSpread,
        Param::Damping,
        Param::Stiffness,
        Param::Cubic,
        Param::DriveFrequency,
        Param::AD,
        Param::Lambda,
        Param::OmegaZ,
        Param::NoiseD,
        Param::TauC,
    ];

    /// Key in the grid file and column name in the CSV.
    pub const fn key(self) -> &'static str {
        match self {
            Param::N => "n",
            Param::Coupling => "coupling",
            Param::Mass => "mass",
            Param::MassSpread => "mass_spread",
            Param::Damping => "damping",
            Param::Stiffness => "stiffness",
            Param::Cubic => "cubic",
            Param::DriveFrequency => "drive_frequency",
            Param::AD => "A_d",
            Param::Lambda => "lambda",
            Param::OmegaZ => "Omega_z",
            Param::NoiseD => "noise_D",
            Param::TauC => "tau_c",
        }
    }

    /// SI unit, for messages and docs/grid.md.
    pub fn unit(self) -> &'static str {
        match self {
            Param::N | Param::Coupling => "1",
            Param::Mass => "kg",
            Param::MassSpread => "1",
            Param::Damping => "N s/m",
            Param::Stiffness => "N/m",
            Param::Cubic => "N/m^3",
            Param::DriveFrequency => "rad/s",
            Param::AD => "N",
            Param::Lambda => "N/m",
            Param::OmegaZ => "rad/s",
            Param::NoiseD => "N^2 s",
            Param::TauC => "s",
        }
    }

    /// The topology an axis value of `coupling` stands for (its index in [`Coupling::ALL`]).
    pub fn coupling_of(v: f64) -> Coupling {
        Coupling::ALL[v as usize]
    }

    pub fn from_key(key: &str) -> Option<Param> {
        Param::ALL.into_iter().find(|p| p.key() == key)
    }

    pub fn domain(self) -> Domain {
        match self {
            Param::N => Domain::RingSize,
            Param::Coupling => Domain::Topology,
            Param::Mass | Param::Stiffness | Param::DriveFrequency | Param::TauC => {
                Domain::Positive
            }
            Param::Damping | Param::NoiseD => Domain::NonNegative,
            Param::MassSpread => Domain::Fraction,
            Param::Cubic | Param::AD | Param::Lambda | Param::OmegaZ => Domain::Any,
        }
    }

    /// `None` when `v` is allowed, else what is allowed.
    pub fn check(self, v: f64) -> Option<String> {
        let ok = v.is_finite()
            && match self.domain() {
                Domain::RingSize => v.fract() == 0.0 && (2.0..=super::MAX_N as f64).contains(&v),
                Domain::Topology => v == 0.0 || v == 1.0,
                Domain::Positive => v > 0.0,
                Domain::Fraction => (0.0..1.0).contains(&v),
                Domain::NonNegative => v >= 0.0,
                Domain::Any => true,
            };
        if ok {
            return None;
        }
        let allowed = match self.domain() {
            Domain::RingSize => &*format!("an integer from 2 to {}", super::MAX_N),
            Domain::Topology => "\"bidirectional\" or \"unidirectional\"",
            Domain::Positive => "a finite number > 0",
            Domain::Fraction => "a number from 0 up to (not including) 1",
            Domain::NonNegative => "a finite number >= 0",
            Domain::Any => "a finite number",
        };
        match self.unit() {
            "1" => Some(format!("must be {allowed}, got {v}")),
            unit => Some(format!("must be {allowed} (in {unit}), got {v}")),
        }
    }

    pub fn get(self, p: &Physical) -> f64 {
        match self {
            Param::N => p.n as f64,
            Param::Coupling => f64::from(p.coupling == Coupling::Unidirectional),
            Param::Mass => p.mass,
            Param::MassSpread => p.mass_spread,
            Param::Damping => p.damping,
            Param::Stiffness => p.stiffness,
            Param::Cubic => p.cubic,
            Param::DriveFrequency => p.drive_frequency,
            Param::AD => p.a_d,
            Param::Lambda => p.lambda,
            Param::OmegaZ => p.omega_z,
            Param::NoiseD => p.noise_d,
            Param::TauC => p.tau_c,
        }
    }

    pub fn set(self, p: &mut Physical, v: f64) {
        match self {
            Param::N => p.n = v as usize,
            Param::Coupling => {
                p.coupling =
                    if v == 0.0 { Coupling::Bidirectional } else { Coupling::Unidirectional }
            }
            Param::Mass => p.mass = v,
            Param::MassSpread => p.mass_spread = v,
            Param::Damping => p.damping = v,
            Param::Stiffness => p.stiffness = v,
            Param::Cubic => p.cubic = v,
            Param::DriveFrequency => p.drive_frequency = v,
            Param::AD => p.a_d = v,
            Param::Lambda => p.lambda = v,
            Param::OmegaZ => p.omega_z = v,
            Param::NoiseD => p.noise_d = v,
            Param::TauC => p.tau_c = v,
        }
    }
}
