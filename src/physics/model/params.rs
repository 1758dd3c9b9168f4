//! Physical parameters of a ring (SI units, Table I defaults) and their dimensionless form.

use super::real::Real;

/// How the drive axes of neighbouring gyroscopes are coupled.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Coupling {
    /// `λ (x_{j+1} − 2 x_j + x_{j−1})`, eq. (2) of the paper.
    Bidirectional,
    /// `λ (x_{j−1} − x_j)`: each gyroscope is pulled by its predecessor only.
    Unidirectional,
}

impl Coupling {
    /// In the order of their axis values 0 and 1.
    pub const ALL: [Coupling; 2] = [Coupling::Bidirectional, Coupling::Unidirectional];

    pub fn from_name(name: &str) -> Option<Coupling> {
        Coupling::ALL.into_iter().find(|c| c.name() == name)
    }

    pub fn name(self) -> &'static str {
        match self {
            Coupling::Bidirectional => "bidirectional",
            Coupling::Unidirectional => "unidirectional",
        }
    }
}

/// One ring in SI units: eq. (2) with the per-gyroscope masses of eq. (8).
///
/// For gyroscope j (indices mod N):
/// $$ m_j \ddot x_j + c\dot x_j + \kappa x_j + \mu x_j^3 = A_d \sin w_d t + 2 m_j\Omega_z \dot y_j +
///    \mathrm{coupling}_j $$
/// $$ m_j \ddot y_j + c\dot y_j + \kappa y_j + \mu y_j^3 = -2 m_j\Omega_z \dot x_j + \eta_j(t) $$
/// $$ \dot\eta_j = -\eta_j/\tau_c + (\sqrt{2D}/\tau_c)\,\xi_j(t) $$
/// with η_j independent Ornstein–Uhlenbeck noises, ⟨η_j(t) η_j(s)⟩ = (D/τ_c) e^{−|t−s|/τ_c}.
#[derive(Clone, Debug, PartialEq)]
pub struct Physical {
    /// Ring size N ≥ 2.
    pub n: usize,
    pub coupling: Coupling,
    /// m: nominal mass of every gyroscope (kg), unless `masses` is given.
    pub mass: f64,
    /// m_j of each gyroscope (kg); overrides `mass` when present.
    pub masses: Option<Vec<f64>>,
    /// s: without `masses`, m_j = m (1 + s u_j) with u_j uniform in [−1, 1) drawn from
    /// `mass_seed` (eq. 8's mass mismatch; the paper uses s = 0.1).
    pub mass_spread: f64,
    /// Seed of the mass draws (the grid's `integration.seed`).
    pub mass_seed: u64,
    /// c (N s/m), drive and sense axes alike.
    pub damping: f64,
    /// κ (N/m).
    pub stiffness: f64,
    /// μ (N/m³).
    pub cubic: f64,
    /// w_d (rad/s).
    pub drive_frequency: f64,
    /// A_d (N).
    pub a_d: f64,
    /// λ (N/m).
    pub lambda: f64,
    /// Ω_z (rad/s).
    pub omega_z: f64,
    /// D: intensity of the sense-axis noise (N² s); 0 for none.
    pub noise_d: f64,
    /// τ_c: correlation time of the noise (s).
    pub tau_c: f64,
    /// Index of the grid point, which keys the noise stream together with `mass_seed`.
    pub point: u64,
}

impl Default for Physical {
    /// Table I of the paper, N = 3, bidirectional, λ = −0.883, Ω_z = 308 (Fig. 6).
    fn default() -> Self {
        Physical {
            n: 3,
            coupling: Coupling::Bidirectional,
            mass: 1.0e-9,
            masses: None,
            mass_spread: 0.0,
            mass_seed: 1,
            damping: 5.1472e-7,
            stiffness: 2.6494,
            cubic: 2.933,
            drive_frequency: 5.165e4,
            a_d: 1.0e-3,
            lambda: -0.883,
            omega_z: 308.0,
            noise_d: 0.0,
            tau_c: 1.0e-2,
            point: 0,
        }
    }
}

impl Physical {
    /// Mass of gyroscope j (kg).
    pub fn mass_of(&self, j: usize) -> f64 {
        match &self.masses {
            Some(m) => m[j],
            None if self.mass_spread != 0.0 => {
                self.mass * (1.0 + self.mass_spread * mass_draw(self.mass_seed, j))
            }
            None => self.mass,
        }
    }

    /// Reference mass for the time scale: `mass`, or the mean of the gyroscopes' masses.
    pub fn reference_mass(&self) -> f64 {
        match (&self.masses, self.mass_spread) {
            (None, 0.0) => self.mass,
            _ => (0..self.n).map(|j| self.mass_of(j)).sum::<f64>() / self.n as f64,
        }
    }

    /// The scales of the dimensionless form: time τ = w0 t, length x = L X.
    pub fn scales(&self) -> Scales {
        let w0 = (self.stiffness / self.reference_mass()).sqrt();
        let force = self.a_d.abs();
        let length = if force > 0.0 && self.damping > 0.0 {
            force / (self.damping * w0)
        } else if force > 0.0 {
            force / self.stiffness
        } else {
            1.0
        };
        Scales { w0, length }
    }

    /// The dimensionless coefficients of this ring, in scalar type `T`.
    pub fn ring<T: Real>(&self) -> RingParams<T> {
        let Scales { w0, length } = self.scales();
        let per = |f: &dyn Fn(f64) -> f64| -> Vec<T> {
            (0..self.n).map(|j| T::from_f64(f(self.mass_of(j)))).collect()
        };
        RingParams {
            n: self.n,
            coupling: self.coupling,
            damping: per(&|m| self.damping / (m * w0)),
            stiffness: per(&|m| self.stiffness / (m * w0 * w0)),
            cubic: per(&|m| self.cubic * length * length / (m * w0 * w0)),
            force: per(&|m| self.a_d / (m * length * w0 * w0)),
            lambda: per(&|m| self.lambda / (m * w0 * w0)),
            coriolis: T::from_f64(2.0 * self.omega_z / w0),
            drive_frequency: self.drive_frequency / w0,
            noise_gain: if self.noise_d > 0.0 {
                let sigma = (self.noise_d / self.tau_c).sqrt();
                per(&|m| sigma / (m * w0 * w0 * length))
            } else {
                Vec::new()
            },
            noise_time: self.tau_c * w0,
        }
    }

    /// The OU noise of this ring for the dimensionless step `h`; `None` without noise.
    pub fn noise<T: Real>(&self, ring: &RingParams<T>, h: f64) -> Option<super::Noise<T>> {
        if ring.noise_gain.is_empty() {
            return None;
        }
        let a = (-0.5 * h / ring.noise_time).exp();
        Some(super::Noise {
            key: super::noise::ring_key(self.mass_seed, self.point),
            gain: ring.noise_gain.clone(),
            decay: T::from_f64(a),
            kick: T::from_f64((1.0 - a * a).sqrt()),
        })
    }
}

/// u_j in [−1, 1) of the mass draw of gyroscope j: its own stream of the counter-based
/// generator, apart from the initial perturbation's.
pub fn mass_draw(seed: u64, j: usize) -> f64 {
    super::random::uniform(seed ^ 0x6D61_7373_6573_0000, j as u64)
}

/// Time and length scales of the dimensionless form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scales {
    /// w0 = sqrt(κ / m) (rad/s): dimensionless time is τ = w0 t.
    pub w0: f64,
    /// L (m): x = L X. L = |A_d| / (c w0), the resonant amplitude of a linear gyroscope.
    pub length: f64,
}

/// Dimensionless ring, every equation divided by m_j w0² L (′ = d/dτ):
/// $$ X_j'' = f_j \sin(\nu\tau) - \gamma_j X_j' - k_j X_j - \beta_j X_j^3 + g Y_j' + l_j C_j(X) $$
/// $$ Y_j'' = -\gamma_j Y_j' - k_j Y_j - \beta_j Y_j^3 - g X_j' $$
/// with γ_j = c/(m_j w0), k_j = κ/(m_j w0²), β_j = μL²/(m_j w0²), f_j = A_d/(m_j L w0²),
/// l_j = λ/(m_j w0²), g = 2Ω_z/w0, ν = w_d/w0 and C_j the coupling stencil; with noise, Y_j''
/// gains q_j z_j, z_j = η_j / sqrt(D/τ_c) a unit OU process of correlation time θ = τ_c w0 and
/// q_j = sqrt(D/τ_c)/(m_j w0² L).
// Keep in sync with `RingParams` in shaders/ring.wgsl (once the GPU backend lands).
#[derive(Clone, Debug, PartialEq)]
pub struct RingParams<T> {
    pub n: usize,
    pub coupling: Coupling,
    pub damping: Vec<T>,
    pub stiffness: Vec<T>,
    pub cubic: Vec<T>,
    pub force: Vec<T>,
    pub lambda: Vec<T>,
    pub coriolis: T,
    /// ν = w_d / w0; the drive itself comes from a table indexed by the step number.
    pub drive_frequency: f64,
    /// q_j; empty without noise.
    pub noise_gain: Vec<T>,
    /// θ = τ_c w0.
    pub noise_time: f64,
}

impl<T: PartialEq> RingParams<T> {
    /// Whether the permutation `sigma` (gyroscope j to `sigma[j]`) maps the ring's
    /// coefficients onto themselves: gyroscopes j and σ(j) have the same damping, stiffness,
    /// cubic stiffness, drive and coupling for every j. Noise and the topology are the
    /// caller's to check.
    pub fn alike_under(&self, sigma: &[usize]) -> bool {
        [&self.damping, &self.stiffness, &self.cubic, &self.force, &self.lambda]
            .iter()
            .all(|v| sigma.iter().enumerate().all(|(j, &k)| v[j] == v[k]))
    }
}
