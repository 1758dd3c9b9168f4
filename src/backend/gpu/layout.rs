//! What the host uploads and reads back, laid out as shaders/ring.wgsl reads and writes it:
//! the dispatch uniforms, the packed ring parameters, the drive table and the partial sums.

use crate::model::{DriveTable, Noise, Physical, RingParams};
use crate::observables::Sums;
use crate::plan::{lock_in_table, step, Plan};

use super::wgsl;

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
    pub _pad: u32,
}

/// One draw of a noise stream: the two random words and their two normals.
pub type NoiseDraw = ([u32; 2], [f32; 2]);

/// The f32 noise of a model's ring, as the host uploads it and the f32 mirror uses it.
pub(super) fn ring_noise(model: &Physical, plan: &Plan) -> Option<Noise<f32>> {
    let ring: RingParams<f32> = model.ring();
    model.noise(&ring, step(&ring, plan))
}

/// Parameters of `models` as the shader reads them (see `wgsl::params_len`).
pub(super) fn pack_params(models: &[Physical], plan: &Plan, noisy: bool) -> Vec<f32> {
    let n = models.first().map_or(2, |m| m.n);
    let pl = wgsl::params_len(n, noisy);
    let mut params = vec![0f32; models.len() * pl];
    for (r, model) in models.iter().enumerate() {
        let ring: RingParams<f32> = model.ring();
        let dst = &mut params[r * pl..(r + 1) * pl];
        for j in 0..n {
            dst[4 * j..4 * j + 4].copy_from_slice(&[
                ring.damping[j],
                ring.stiffness[j],
                ring.cubic[j],
                ring.force[j],
            ]);
            dst[4 * n + j] = ring.lambda[j];
        }
        dst[5 * n] = ring.coriolis;
        dst[5 * n + 1] = step(&ring, plan) as f32;
        if let Some(noise) = ring_noise(model, plan).filter(|_| noisy) {
            dst[5 * n + 2..6 * n + 2].copy_from_slice(&noise.gain);
            dst[6 * n + 2] = noise.decay;
            dst[6 * n + 3] = noise.kick;
        }
    }
    params
}

/// The model's drive table with its wrap-around entry (sin 2π = sin 0), then cos θ_k.
pub(super) fn drive_values(plan: &Plan) -> Vec<f32> {
    let mut drive = DriveTable::<f32>::new(plan.steps_per_period as usize).sin_half;
    drive.push(drive[0]);
    drive.extend(lock_in_table(plan.steps_per_period).iter().map(|&(_, c)| c as f32));
    drive
}

/// Add one chunk's partial sums (laid out as in shaders/ring.wgsl) to a window's f64 sums.
pub(super) fn add_partial(s: &mut Sums, part: &[f32], count: u64) {
    let n = s.n;
    s.count += count;
    for (k, field) in [&mut s.x, &mut s.x2, &mut s.x_sin, &mut s.x_cos, &mut s.y_sin, &mut s.y_cos]
        .into_iter()
        .enumerate()
    {
        for j in 0..n {
            field[j] += part[k * n + j] as f64;
        }
    }
    let pairs = s.diff2.len();
    for (d, v) in s.diff2.iter_mut().zip(&part[6 * n..6 * n + pairs]) {
        *d += *v as f64;
    }
    s.period_diff = s.period_diff.max(part[6 * n + pairs] as f64);
}
