//! Adaptive transients on the GPU (`transient = "auto"`): the rings of a batch advance one
//! block of periods per dispatch (one settle check, [`crate::physics::settle`], on the host from each
//! ring's largest residual of the block, which the `transient` entry point writes); rings that
//! settled, diverged or reached the cap leave the batch, and the next dispatch runs only those
//! still under way, packed at the front of the buffers, so a settled ring costs nothing more.
//! Then every settled ring is measured from its own state as a fixed-transient run of length
//! zero (a transient of whole periods leaves it at drive phase 0).

use crate::error::Error;
use crate::physics::model::Physical;
use crate::physics::observables::{self, Observables};
use crate::physics::plan::{block_periods, Plan, Transient, DIVERGENCE_BOUND};
use crate::physics::settle::Settling;

use super::context::Context;
use super::layout::{drive_values, pack_params, Chunk, GpuFloat, Layout};
use super::pipelines::{Pipelines, ShaderKey};
use super::submit::{STORAGE, UNIFORM};
use super::wgsl::Precision;

/// How a ring's transient ended.
enum Ended {
    /// Its state at the end (f32 or f64, as the device computes) and its settle check.
    Done(Vec<f64>, Settling),
    /// Diverged after this many periods.
    Diverged(u64),
}

impl Context {
    pub(super) fn run_auto(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[Vec<f64>],
    ) -> Result<Vec<Observables>, Error> {
        let mut ended: Vec<Option<Ended>> = (0..models.len()).map(|_| None).collect();
        {
            let _one_at_a_time = self.busy.lock().unwrap();
            let groups =
                crate::engine::backend::groups(models.iter().map(|m| (m.n, m.coupling, false)));
            for (key, index) in groups {
                let pipelines = self.pipelines(key)?;
                let batch = self.batch_size(key.0, plan.steps_per_period, 0, 1);
                let mut rest = &index[..];
                while !rest.is_empty() {
                    let (part, tail) = rest.split_at(self.pace.rings(key, batch).min(rest.len()));
                    rest = tail;
                    let pace = (key, batch);
                    match self.precision {
                        Precision::F32 => self.transit_batch::<f32>(
                            plan, models, states, part, &pipelines, &mut ended, pace,
                        )?,
                        Precision::F64 => self.transit_batch::<f64>(
                            plan, models, states, part, &pipelines, &mut ended, pace,
                        )?,
                    }
                }
            }
        }
        // The measurements, from the settled states, with no transient left to run.
        let measure = Plan { transient: Transient::Fixed, transient_periods: 0, ..plan.clone() };
        let done: Vec<usize> =
            (0..models.len()).filter(|&i| matches!(ended[i], Some(Ended::Done(..)))).collect();
        let ms: Vec<Physical> = done.iter().map(|&i| models[i].clone()).collect();
        let ss: Vec<Vec<f64>> = done
            .iter()
            .map(|&i| match &ended[i] {
                Some(Ended::Done(s, _)) => s.clone(),
                _ => unreachable!("a settled ring"),
            })
            .collect();
        let mut measured = self.run_rings(&measure, &ms, &ss)?.into_iter();
        Ok((0..models.len())
            .map(|i| match ended[i].take().expect("every ring ended its transient") {
                Ended::Diverged(period) => observables::diverged(models[i].n, period),
                Ended::Done(_, settling) => measured
                    .next()
                    .expect("a measured row per settled ring")
                    .after_transient(settling.periods(), settling.settled()),
            })
            .collect())
    }

    /// The transients of rings `part` of `models` (one size and topology), block by block;
    /// each block (one dispatch) tells the pace of (shader, batch limit) `pace` how long it
    /// took.
    #[allow(clippy::too_many_arguments)]
    fn transit_batch<T: GpuFloat>(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[Vec<f64>],
        part: &[usize],
        pipelines: &Pipelines,
        ended: &mut [Option<Ended>],
        (key, limit): (ShaderKey, usize),
    ) -> Result<(), Error> {
        let n = models[part[0]].n;
        let at = Layout::new(n, false);
        let sl = at.state_len();
        let p = plan.steps_per_period as u64;
        let block = block_periods(plan);
        let drive_buf =
            self.upload("drive", bytemuck::cast_slice(&drive_values::<T>(plan)), STORAGE);
        let keys_buf =
            self.upload("keys", bytemuck::cast_slice(&vec![0u32; 2 * part.len()]), STORAGE);
        // The rings under way: index into `models`, state in T, settle check.
        let mut going: Vec<(usize, Vec<T>, Settling)> = part
            .iter()
            .map(|&i| (i, states[i].iter().map(|&v| T::from_f64(v)).collect(), Settling::new(plan)))
            .collect();
        let mut periods = 0;
        while !going.is_empty() {
            let rings = going.len();
            let len = block.min(plan.max_transient_periods - periods);
            let ms: Vec<Physical> = going.iter().map(|g| models[g.0].clone()).collect();
            let mut state = vec![T::ZERO; rings * sl];
            for (r, g) in going.iter().enumerate() {
                state[r * sl..r * sl + 4 * n].copy_from_slice(&g.1);
            }
            let chunk = Chunk {
                rings: rings as u32,
                steps: (len * p) as u32,
                phase0: 0,
                steps_per_period: p as u32,
                bound: DIVERGENCE_BOUND as f32,
                slot: 0,
                step0: (periods * p) as u32,
                resid: 0,
            };
            let uniform_buf = self.upload("chunk", bytemuck::bytes_of(&chunk), UNIFORM);
            let params = pack_params::<T>(&ms, plan, false);
            let params_buf = self.upload("params", bytemuck::cast_slice(&params), STORAGE);
            let state_buf = self.upload("state", bytemuck::cast_slice(&state), STORAGE);
            let bytes = std::mem::size_of::<T>();
            let resid_bytes = (rings * bytes) as u64;
            let resid_buf = self.buffer("sums", resid_bytes, STORAGE);
            let bind = self.bind_group([
                &uniform_buf,
                &params_buf,
                &state_buf,
                &drive_buf,
                &resid_buf,
                &keys_buf,
            ]);
            let groups = pipelines.workgroups(rings);
            let ([resid, state], seconds) = self.timed(|| {
                self.submit::<T, 2>(
                    "transient block",
                    &bind,
                    &[(&pipelines.transient, 0, groups)],
                    [
                        ("sums readback", &resid_buf, resid_bytes),
                        ("state readback", &state_buf, (rings * sl * bytes) as u64),
                    ],
                )
            })?;
            self.pace.observe(key, rings, seconds, limit);
            periods += len;
            let mut next = Vec::with_capacity(rings);
            for (r, (i, mut s, mut settling)) in going.into_iter().enumerate() {
                let flag = state[r * sl + at.diverged_flag()].to_f64();
                if flag != 0.0 {
                    ended[i] = Some(Ended::Diverged(flag as u64));
                    continue;
                }
                s.copy_from_slice(&state[r * sl..r * sl + 4 * n]);
                let scale = s.iter().fold(0.0f64, |m, v| m.max(v.to_f64().abs()));
                settling.set_floor(T::settle_floor(scale, plan.steps_per_period));
                if settling.block(len, resid[r].to_f64()) {
                    ended[i] = Some(Ended::Done(s.iter().map(|&v| v.to_f64()).collect(), settling));
                } else {
                    next.push((i, s, settling));
                }
            }
            going = next;
        }
        Ok(())
    }
}
