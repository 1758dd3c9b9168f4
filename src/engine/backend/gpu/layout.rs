//! What the host uploads and reads back, laid out as shaders/ring.wgsl reads and writes it:
//! the dispatch uniforms, the packed ring parameters, the drive table and the partial sums.
//! Every offset into a ring's slice of the `params`, `state` and `sums` buffers is declared
//! once, in [`Layout`]: the packer and unpacker here index through it, and the shader
//! generator emits its offsets as the shader's `const`s and unrolled indices.

use crate::physics::model::{DriveTable, Noise, Physical, Real, RingParams};
use crate::physics::observables::{Sums, PAIRWISE_MAX, PER_GYROSCOPE};
use crate::physics::plan::{lock_in_table, step, Plan};
use crate::physics::settle::f32_floor;

/// Offsets (in f32s) into one ring's slice of the buffers, for rings of `n` gyroscopes with or
/// without noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Layout {
    pub n: usize,
    pub noisy: bool,
}

impl Layout {
    pub fn new(n: usize, noisy: bool) -> Layout {
        Layout { n, noisy }
    }

    // `params`: c_j = (γ, k, β, f) (4 each), l_j, the Coriolis factor, the step h, then with
    // noise q_j, the OU half-step decay and kick; padded to a multiple of 4.

    /// c_j: damping, stiffness, cubic, force.
    pub fn coefficients(self, j: usize) -> usize {
        4 * j
    }
    pub fn lambda(self, j: usize) -> usize {
        4 * self.n + j
    }
    pub fn coriolis(self) -> usize {
        5 * self.n
    }
    pub fn step(self) -> usize {
        5 * self.n + 1
    }
    pub fn noise_gain(self, j: usize) -> usize {
        5 * self.n + 2 + j
    }
    pub fn ou_decay(self) -> usize {
        6 * self.n + 2
    }
    pub fn ou_kick(self) -> usize {
        6 * self.n + 3
    }
    /// Floats per ring in `params`.
    pub fn params_len(self) -> usize {
        let used = if self.noisy { self.ou_kick() + 1 } else { self.step() + 1 };
        used.div_ceil(4) * 4
    }

    // `state`: [X, X', Y, Y'] (4N), the divergence flag (0: running, else the period it was
    // found at), then with noise the OU state z_j.

    pub fn diverged_flag(self) -> usize {
        4 * self.n
    }
    pub fn ou_state(self, j: usize) -> usize {
        4 * self.n + 1 + j
    }
    /// Floats per ring in `state`.
    pub fn state_len(self) -> usize {
        if self.noisy {
            self.ou_state(self.n)
        } else {
            self.diverged_flag() + 1
        }
    }

    // `sums`, per ring and measuring chunk: N of each sum of PER_GYROSCOPE; then for
    // N ≤ PAIRWISE_MAX `diff2` of every pair and `period_diff`, for a larger ring
    // `period_diff`, `u2` (N) and the fold (N · steps_per_period), as in `Sums`.

    /// Whether the ring keeps folded sums rather than pair sums (N > [`PAIRWISE_MAX`]).
    pub fn folded(self) -> bool {
        self.n > PAIRWISE_MAX
    }
    /// Sum `field` (an index into [`PER_GYROSCOPE`]) of gyroscope j.
    pub fn sum(self, field: usize, j: usize) -> usize {
        field * self.n + j
    }
    /// Σ (X_j − X_k)² of pair `p` (in the order of [`crate::physics::observables::pairs`]); N ≤
    /// [`PAIRWISE_MAX`] only.
    pub fn diff2(self, p: usize) -> usize {
        PER_GYROSCOPE.len() * self.n + p
    }
    pub fn period_diff(self) -> usize {
        self.diff2(if self.folded() { 0 } else { self.n * (self.n - 1) / 2 })
    }
    /// Σ U_j² of gyroscope j; folded rings only.
    pub fn u2(self, j: usize) -> usize {
        self.period_diff() + 1 + j
    }
    /// The fold of gyroscope j at step `s` of a period of `steps_per_period`; folded rings only.
    pub fn fold(self, j: usize, s: usize, steps_per_period: usize) -> usize {
        self.u2(self.n) + j * steps_per_period + s
    }
    /// Floats per ring and chunk in `sums` that do not depend on the steps per period.
    pub fn sums_fixed(self) -> usize {
        if self.folded() {
            self.u2(self.n)
        } else {
            self.period_diff() + 1
        }
    }
    /// Floats per ring and chunk in `sums`, sampled `steps_per_period` times a period.
    pub fn sums_len(self, steps_per_period: u32) -> usize {
        let fold = if self.folded() { self.n * steps_per_period as usize } else { 0 };
        self.sums_fixed() + fold
    }
}

/// Invocations per workgroup; keep in sync with `@workgroup_size` in shaders/ring.wgsl.
pub(super) const WORKGROUP: u32 = 64;
/// Largest batch of rings per submission.
pub(super) const MAX_BATCH: usize = 1 << 20;

/// Uniforms of one dispatch. Keep in sync with `Chunk` in shaders/ring.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Chunk {
    pub rings: u32,
    pub steps: u32,
    pub phase0: u32,
    pub steps_per_period: u32,
    pub bound: f32,
    pub slot: u32,
    /// Global step index at the start of the chunk (the noise counter).
    pub step0: u32,
    /// Float offset in `sums` where a transient chunk writes each ring's largest residual
    /// (`resid + r`), or [`NO_RESIDUAL`].
    pub resid: u32,
}

/// `Chunk::resid` of a chunk that writes no residuals.
pub const NO_RESIDUAL: u32 = u32::MAX;

/// One draw of a noise stream: the two random words and their two normals.
pub type NoiseDraw = ([u32; 2], [f64; 2]);

/// The noise of a model's ring in `T`, as the host uploads it (and the f32 mirror and the CPU
/// use it).
pub(super) fn ring_noise<T: Real>(model: &Physical, plan: &Plan) -> Option<Noise<T>> {
    let ring: RingParams<T> = model.ring();
    model.noise(&ring, step(&ring, plan))
}

/// A float the shaders compute and store in: f32, or f64 on an adapter with SHADER_F64.
pub(super) trait GpuFloat: Real + bytemuck::Pod {
    /// The residual rounding leaves of one period (the settle check's floor), for a ring whose
    /// largest displacement is `scale`: f32's ([`f32_floor`]), or none in f64, as on the CPU.
    fn settle_floor(scale: f64, steps_per_period: u32) -> f64;
}

impl GpuFloat for f32 {
    fn settle_floor(scale: f64, steps_per_period: u32) -> f64 {
        f32_floor(scale, steps_per_period)
    }
}

impl GpuFloat for f64 {
    fn settle_floor(_scale: f64, _steps_per_period: u32) -> f64 {
        0.0
    }
}

/// Parameters of `models` as the shader reads them (see [`Layout`]), in `T`, noise included.
pub(super) fn pack_params<T: GpuFloat>(models: &[Physical], plan: &Plan, noisy: bool) -> Vec<T> {
    let n = models.first().map_or(2, |m| m.n);
    let at = Layout::new(n, noisy);
    let pl = at.params_len();
    let mut params = vec![T::ZERO; models.len() * pl];
    for (r, model) in models.iter().enumerate() {
        let ring: RingParams<T> = model.ring();
        let dst = &mut params[r * pl..(r + 1) * pl];
        for j in 0..n {
            let c = at.coefficients(j);
            dst[c..c + 4].copy_from_slice(&[
                ring.damping[j],
                ring.stiffness[j],
                ring.cubic[j],
                ring.force[j],
            ]);
            dst[at.lambda(j)] = ring.lambda[j];
        }
        dst[at.coriolis()] = ring.coriolis;
        dst[at.step()] = T::from_f64(step(&ring, plan));
        if let Some(noise) = ring_noise::<T>(model, plan).filter(|_| noisy) {
            dst[at.noise_gain(0)..at.noise_gain(n)].copy_from_slice(&noise.gain);
            dst[at.ou_decay()] = noise.decay;
            dst[at.ou_kick()] = noise.kick;
        }
    }
    params
}

/// The model's drive table with its wrap-around entry (sin 2π = sin 0), then cos θ_k.
pub(super) fn drive_values<T: GpuFloat>(plan: &Plan) -> Vec<T> {
    let mut drive = DriveTable::<T>::new(plan.steps_per_period as usize).sin_half;
    drive.push(drive[0]);
    drive.extend(lock_in_table(plan.steps_per_period).iter().map(|&(_, c)| T::from_f64(c)));
    drive
}

/// Add one chunk's partial sums (laid out as [`Layout`] says) to a window's f64 sums.
pub(super) fn add_partial<T: GpuFloat>(s: &mut Sums, part: &[T], count: u64) {
    let at = Layout::new(s.n, false);
    s.count += count;
    for (k, field) in s.per.iter_mut().enumerate() {
        for (j, v) in field.iter_mut().enumerate() {
            *v += part[at.sum(k, j)].to_f64();
        }
    }
    for (p, d) in s.diff2.iter_mut().enumerate() {
        *d += part[at.diff2(p)].to_f64();
    }
    if at.folded() {
        for (j, v) in s.u2.iter_mut().enumerate() {
            *v += part[at.u2(j)].to_f64();
        }
        let p = s.fold.len() / s.n;
        for (i, f) in s.fold.iter_mut().enumerate() {
            *f += part[at.fold(i / p, i % p, p)].to_f64();
        }
    }
    s.period_diff = s.period_diff.max(part[at.period_diff()].to_f64());
}
