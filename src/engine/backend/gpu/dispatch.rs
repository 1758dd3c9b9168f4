//! The work on an opened device: upload, dispatch, read back. Every batch of rings, every
//! monodromy batch and the noise check go through the helpers at the end of this file: one
//! encode-submit sequence and its read-back, and buffers kept across batches (one per role,
//! grown when a batch needs more, dropped after a failure). Batches of rings with a fixed
//! transient are in flight two at a time, in two sets of buffers ([`Context::run_rings`]).

use std::marker::PhantomData;
use std::sync::atomic::Ordering;

use rayon::prelude::*;

use crate::error::Error;
use crate::physics::model::{Coupling, Physical};
use crate::physics::observables::{self, Observables, Sums};
use crate::physics::plan::{Plan, Transient, DIVERGENCE_BOUND};
use crate::physics::settle::Settling;

use super::context::Context;
use super::layout::{
    add_partial, drive_values, pack_params, ring_noise, Chunk, GpuFloat, Layout, NoiseDraw,
    MAX_BATCH, NO_RESIDUAL, WORKGROUP,
};
use super::pipelines::{Pipelines, ShaderKey};
use super::schedule::{pieces, Piece};
use super::submit::{Dispatch, Launched, STORAGE, UNIFORM};
use super::wgsl::Precision;

/// The roles of a ring batch's kept buffers: one set per batch in flight.
struct BatchRoles {
    chunks: &'static str,
    params: &'static str,
    state: &'static str,
    drive: &'static str,
    keys: &'static str,
    sums: &'static str,
    sums_read: &'static str,
    state_read: &'static str,
}

const BATCH_ROLES: [BatchRoles; 2] = [
    BatchRoles {
        chunks: "chunks",
        params: "params",
        state: "state",
        drive: "drive",
        keys: "keys",
        sums: "sums",
        sums_read: "sums readback",
        state_read: "state readback",
    },
    BatchRoles {
        chunks: "chunks 1",
        params: "params 1",
        state: "state 1",
        drive: "drive 1",
        keys: "keys 1",
        sums: "sums 1",
        sums_read: "sums readback 1",
        state_read: "state readback 1",
    },
];

/// The rings of one shader in a call of [`Context::run_rings`]: their indices, the shader's
/// pipelines, and the call's chunk schedule.
#[derive(Clone, Copy)]
struct Group<'a> {
    key: ShaderKey,
    index: &'a [usize],
    pipelines: &'a Pipelines,
    schedule: &'a [Piece],
}

/// A batch of rings submitted and not read back yet, with what reducing its rows needs.
struct InFlightBatch<T> {
    launched: Launched<2>,
    submitted: std::time::Instant,
    n: usize,
    rings: usize,
    at: Layout,
    resid_rows: Vec<(u64, Option<usize>)>,
    scales: Vec<crate::physics::model::Scales>,
    _float: PhantomData<T>,
}

impl Context {
    pub(super) fn run_rings(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[Vec<f64>],
    ) -> Result<Vec<Observables>, Error> {
        let _one_at_a_time = self.busy.lock().unwrap();
        let groups = crate::engine::backend::groups(
            models.iter().map(|m| -> ShaderKey { (m.n, m.coupling, m.noise_d > 0.0) }),
        );
        if plan.transient == Transient::Auto {
            drop(_one_at_a_time);
            return self.run_auto(plan, models, states);
        }
        let schedule = pieces(plan);
        let mut out: Vec<Option<Observables>> = vec![None; models.len()];
        for (key, index) in groups {
            let pipelines = self.pipelines(key)?;
            let group = Group { key, index: &index, pipelines: &pipelines, schedule: &schedule };
            match self.precision {
                Precision::F32 => self.run_group::<f32>(plan, models, states, &group, &mut out),
                Precision::F64 => self.run_group::<f64>(plan, models, states, &group, &mut out),
            }?;
        }
        Ok(out.into_iter().map(|o| o.expect("every ring is in one group")).collect())
    }

    /// The rings `group.index` of one shader, batch after batch into `out`, two batches in
    /// flight (unless [`Context::in_flight`] says one): the next batch is packed, uploaded
    /// (into the other set of buffers) and submitted before the current one is read back, so
    /// that the device runs it while the host reads back and reduces the current one. Batches
    /// are independent of each other: the rows are the same however the rings are batched.
    fn run_group<T: GpuFloat>(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[Vec<f64>],
        group: &Group,
        out: &mut [Option<Observables>],
    ) -> Result<(), Error> {
        let Group { key, index, pipelines, schedule } = *group;
        let slots = schedule.iter().filter(|p| p.measure.is_some()).count();
        let transients = schedule.len() - slots;
        let batch = self.batch_size(key.0, plan.steps_per_period, slots, transients);
        // The longest dispatch's share of a batch's pass time, for the pace.
        let total: u64 = schedule.iter().map(|p| p.steps).sum();
        let longest = schedule.iter().map(|p| p.steps).max().unwrap_or(0);
        let share = longest as f64 / total.max(1) as f64;
        let mut rest = index;
        let mut flying: Option<(&[usize], InFlightBatch<T>)> = None;
        // When the batch before the one landing was done (the device's time for a batch,
        // without timestamps, runs from the later of its submission and that).
        let mut previous_done: Option<std::time::Instant> = None;
        let mut land = |flight: Option<(&[usize], InFlightBatch<T>)>| -> Result<(), Error> {
            let Some((part, batch_in_flight)) = flight else { return Ok(()) };
            let submitted = batch_in_flight.submitted;
            let (rows, pass_seconds) = self.land_batch(plan, batch_in_flight, schedule)?;
            let done = std::time::Instant::now();
            let since = previous_done.map_or(submitted, |p| p.max(submitted));
            let seconds = pass_seconds.unwrap_or_else(|| (done - since).as_secs_f64());
            previous_done = Some(done);
            self.pace.observe(key, part.len(), seconds * share, batch);
            for (&i, o) in part.iter().zip(rows) {
                out[i] = Some(o);
            }
            Ok(())
        };
        let overlap = self.in_flight.load(Ordering::Relaxed) >= 2;
        let mut set = 0;
        while !rest.is_empty() || flying.is_some() {
            if !overlap {
                land(flying.take())?;
            }
            let next = if rest.is_empty() {
                None
            } else {
                // Sized from what the batches landed so far measured (one batch behind).
                let (part, tail) = rest.split_at(self.pace.rings(key, batch).min(rest.len()));
                rest = tail;
                let ms: Vec<Physical> = part.iter().map(|&i| models[i].clone()).collect();
                let ss: Vec<&[f64]> = part.iter().map(|&i| &states[i][..]).collect();
                let launched = self.launch_batch::<T>(plan, &ms, &ss, pipelines, schedule, set)?;
                if flying.is_some() {
                    self.overlapped.fetch_add(1, Ordering::Relaxed);
                }
                set = 1 - set;
                Some((part, launched))
            };
            land(flying.take())?;
            flying = next;
        }
        Ok(())
    }

    /// Pack, upload into buffer set `set` and submit one batch of rings (without waiting).
    fn launch_batch<T: GpuFloat>(
        &self,
        plan: &Plan,
        models: &[Physical],
        states: &[&[f64]],
        pipelines: &Pipelines,
        schedule: &[Piece],
        set: usize,
    ) -> Result<InFlightBatch<T>, Error> {
        let slots = schedule.iter().filter(|p| p.measure.is_some()).count();
        let roles = &BATCH_ROLES[set];
        let n = models[0].n;
        let rings = models.len();
        let p = plan.steps_per_period as u64;
        let noisy = pipelines.rng_check.is_some();
        let at = Layout::new(n, noisy);
        let (sl, ul) = (at.state_len(), at.sums_len(plan.steps_per_period));

        let params = pack_params::<T>(models, plan, noisy);
        let mut state = vec![T::ZERO; rings * sl];
        let mut keys = vec![0u32; 2 * rings];
        let mut scales = Vec::with_capacity(rings);
        for (r, model) in models.iter().enumerate() {
            for (d, v) in state[r * sl..r * sl + 4 * n].iter_mut().zip(states[r]) {
                *d = T::from_f64(*v);
            }
            if let Some(noise) = ring_noise::<T>(model, plan) {
                state[r * sl + at.ou_state(0)..r * sl + at.ou_state(n)]
                    .copy_from_slice(&noise.start(n));
                keys[2 * r..2 * r + 2].copy_from_slice(&noise.key);
            }
            scales.push(model.scales());
        }
        let drive = drive_values::<T>(plan);
        let bytes = std::mem::size_of::<T>();

        // Each transient chunk of whole periods writes its residuals after the partial sums,
        // one row of `rings` floats per chunk, for the settle check.
        let resid_base = slots.max(1) * rings * ul;
        let whole = |piece: &Piece| piece.start.is_multiple_of(p) && piece.steps.is_multiple_of(p);
        let mut resid_rows = Vec::new();
        let align = self.limits.min_uniform_buffer_offset_alignment.max(32) as usize;
        let mut uniforms = vec![0u8; align * schedule.len()];
        for (k, piece) in schedule.iter().enumerate() {
            let resid = match piece.measure {
                None if whole(piece) => {
                    resid_rows.push((piece.steps / p, Some(resid_base + resid_rows.len() * rings)));
                    resid_rows.last().and_then(|r| r.1).map_or(NO_RESIDUAL, |o| o as u32)
                }
                None => {
                    resid_rows.push((piece.steps / p, None));
                    NO_RESIDUAL
                }
                Some(_) => NO_RESIDUAL,
            };
            let c = Chunk {
                rings: rings as u32,
                steps: piece.steps as u32,
                phase0: (piece.start % p) as u32,
                steps_per_period: p as u32,
                bound: DIVERGENCE_BOUND as f32,
                slot: piece.measure.map_or(0, |m| m.0),
                step0: piece.start as u32,
                resid,
            };
            uniforms[k * align..k * align + std::mem::size_of::<Chunk>()]
                .copy_from_slice(bytemuck::bytes_of(&c));
        }

        let uniform_buf = self.upload(roles.chunks, &uniforms, UNIFORM);
        let params_buf = self.upload(roles.params, bytemuck::cast_slice(&params), STORAGE);
        let state_buf = self.upload(roles.state, bytemuck::cast_slice(&state), STORAGE);
        let drive_buf = self.upload(roles.drive, bytemuck::cast_slice(&drive), STORAGE);
        let keys_buf = self.upload(roles.keys, bytemuck::cast_slice(&keys), STORAGE);
        let sums_bytes = ((resid_base + resid_rows.len() * rings) * bytes) as u64;
        let sums_buf = self.buffer(roles.sums, sums_bytes, STORAGE);
        if at.folded() {
            // The measuring chunks add to their fold, so it starts at zero (each chunk has its
            // own slot: once per batch is enough), cleared on the device, before the chunks in
            // the queue's order.
            let mut clear = self.device.create_command_encoder(&Default::default());
            clear.clear_buffer(&sums_buf, 0, Some(sums_bytes));
            self.queue.submit([clear.finish()]);
        }
        let state_bytes = (rings * sl * bytes) as u64;

        let bind = self.bind_group([
            &uniform_buf,
            &params_buf,
            &state_buf,
            &drive_buf,
            &sums_buf,
            &keys_buf,
        ]);

        let groups = pipelines.workgroups(rings);
        let dispatches: Vec<Dispatch> = schedule
            .iter()
            .enumerate()
            .map(|(k, piece)| {
                let pipeline =
                    if piece.measure.is_some() { &pipelines.measure } else { &pipelines.transient };
                (pipeline, (k * align) as u32, groups)
            })
            .collect();
        let submitted = std::time::Instant::now();
        let launched = self.launch(
            "ring chunks",
            &bind,
            &dispatches,
            [(roles.sums_read, &sums_buf, sums_bytes), (roles.state_read, &state_buf, state_bytes)],
            set,
        )?;
        Ok(InFlightBatch {
            launched,
            submitted,
            n,
            rings,
            at,
            resid_rows,
            scales,
            _float: PhantomData,
        })
    }

    /// Read `flight` back and reduce every ring's sums to its row; with the seconds of its
    /// compute pass where timestamps measure it.
    fn land_batch<T: GpuFloat>(
        &self,
        plan: &Plan,
        flight: InFlightBatch<T>,
        schedule: &[Piece],
    ) -> Result<(Vec<Observables>, Option<f64>), Error> {
        let ([sums, state], seconds) = self.land::<T, 2>(&flight.launched)?;
        let InFlightBatch { n, rings, at, resid_rows, scales, .. } = flight;
        let (sl, ul) = (at.state_len(), at.sums_len(plan.steps_per_period));
        let slots = schedule.iter().filter(|p| p.measure.is_some()).count();
        let counts: Vec<u64> =
            schedule.iter().filter(|p| p.measure.is_some()).map(|p| p.steps).collect();
        let windows: Vec<usize> = schedule.iter().filter_map(|p| p.measure.map(|m| m.1)).collect();
        // The observables of each ring from its sums, rings spread over the threads (at large
        // N the pair distances cost O(N² steps_per_period) each).
        let rows = (0..rings)
            .into_par_iter()
            .map(|r| {
                let flag = state[r * sl + at.diverged_flag()].to_f64();
                if flag != 0.0 {
                    return observables::diverged(n, flag as u64);
                }
                let mut per_window =
                    vec![Sums::new(n, plan.steps_per_period); plan.windows as usize];
                for slot in 0..slots {
                    let o = (slot * rings + r) * ul;
                    add_partial(&mut per_window[windows[slot]], &sums[o..o + ul], counts[slot]);
                }
                let end: Vec<f64> =
                    state[r * sl..r * sl + 4 * n].iter().map(|&v| v.to_f64()).collect();
                // The settle check of the fixed transient, from the residuals of its chunks
                // (none for chunks that are not whole periods: then not settled).
                let mut settling = Settling::new(plan);
                let mut judged = true;
                let scale = end.iter().fold(0.0f64, |m: f64, v: &f64| m.max(v.abs()));
                settling.set_floor(T::settle_floor(scale, plan.steps_per_period));
                for &(periods, row) in &resid_rows {
                    match row {
                        Some(o) => {
                            settling.block(periods, sums[o + r].to_f64());
                        }
                        None => judged = false,
                    }
                }
                Observables {
                    transient_periods: plan.transient_periods,
                    settled: judged && settling.settled(),
                    ..observables::finish(&per_window, &scales[r], end)
                }
            })
            .collect();
        Ok((rows, seconds))
    }

    pub(super) fn monodromies(
        &self,
        models: &[Physical],
        plan: &Plan,
        states: &[&[f64]],
        steps: u32,
    ) -> Result<Vec<Vec<f64>>, Error> {
        let _one_at_a_time = self.busy.lock().unwrap();
        let Some(first) = models.first() else { return Ok(Vec::new()) };
        let dim = 4 * first.n;
        let pipelines = self.pipelines((first.n, first.coupling, false))?;
        let max =
            self.limits.max_storage_buffer_binding_size.min(self.limits.max_buffer_size) as usize;
        let by_dispatch = self.limits.max_compute_workgroups_per_dimension as usize
            * self.per_workgroup(first.n)
            / dim;
        let batch =
            (max / (self.precision.bytes() * dim * dim)).min(by_dispatch).clamp(1, MAX_BATCH);
        let mut out = Vec::with_capacity(models.len());
        for (m, s) in models.chunks(batch).zip(states.chunks(batch)) {
            let p = &pipelines;
            out.extend(match self.precision {
                Precision::F32 => self.monodromy_batch::<f32>(m, plan, s, steps, p)?,
                Precision::F64 => self.monodromy_batch::<f64>(m, plan, s, steps, p)?,
            });
        }
        Ok(out)
    }

    fn monodromy_batch<T: GpuFloat>(
        &self,
        models: &[Physical],
        plan: &Plan,
        states: &[&[f64]],
        steps: u32,
        pipelines: &Pipelines,
    ) -> Result<Vec<Vec<f64>>, Error> {
        let n = models[0].n;
        let (dim, sl, rings) = (4 * n, Layout::new(n, false).state_len(), models.len());
        let mut state = vec![T::ZERO; rings * sl];
        for (r, s) in states.iter().enumerate() {
            for (d, v) in state[r * sl..r * sl + dim].iter_mut().zip(s.iter()) {
                *d = T::from_f64(*v);
            }
        }
        let chunk = Chunk {
            rings: rings as u32,
            steps,
            phase0: 0,
            steps_per_period: plan.steps_per_period,
            bound: DIVERGENCE_BOUND as f32,
            slot: 0,
            step0: 0,
            resid: NO_RESIDUAL,
        };
        let uniform_buf = self.upload("chunk", bytemuck::bytes_of(&chunk), UNIFORM);
        let params = pack_params::<T>(models, plan, false);
        let params = self.upload("params", bytemuck::cast_slice(&params), STORAGE);
        let state_buf = self.upload("state", bytemuck::cast_slice(&state), STORAGE);
        let drive = drive_values::<T>(plan);
        let drive_buf = self.upload("drive", bytemuck::cast_slice(&drive), STORAGE);
        let bytes = (rings * dim * dim * std::mem::size_of::<T>()) as u64;
        let out_buf = self.buffer("monodromy", bytes, STORAGE);
        let keys_buf = self.upload("keys", bytemuck::cast_slice(&[0u32; 2]), STORAGE);
        let bind =
            self.bind_group([&uniform_buf, &params, &state_buf, &drive_buf, &out_buf, &keys_buf]);
        let groups = pipelines.workgroups(rings * dim);
        let [m] = self.submit::<T, 1>(
            "variational",
            &bind,
            &[(&pipelines.variational, 0, groups)],
            [("monodromy readback", &out_buf, bytes)],
        )?;
        Ok(m.chunks(dim * dim).map(|c| c.iter().map(|v| v.to_f64()).collect()).collect())
    }

    pub(super) fn noise_draws(
        &self,
        key: [u32; 2],
        j: u32,
        count: u32,
    ) -> Result<Vec<NoiseDraw>, Error> {
        match self.precision {
            Precision::F32 => self.noise_draws_in::<f32>(key, j, count),
            Precision::F64 => self.noise_draws_in::<f64>(key, j, count),
        }
    }

    fn noise_draws_in<T: GpuFloat>(
        &self,
        key: [u32; 2],
        j: u32,
        count: u32,
    ) -> Result<Vec<NoiseDraw>, Error> {
        let _one_at_a_time = self.busy.lock().unwrap();
        let pipelines = self.pipelines((2, Coupling::Bidirectional, true))?;
        let pipeline = pipelines.rng_check.as_ref().expect("a noisy shader has rng_check");
        let chunk = Chunk { rings: count, ..bytemuck::Zeroable::zeroed() };
        let uniform_buf = self.upload("chunk", bytemuck::bytes_of(&chunk), UNIFORM);
        let dummy = self.upload("unused", &[0u8; 16], STORAGE);
        let state_buf = self.upload("unused state", &[0u8; 16], STORAGE);
        let keys_buf = self.upload("keys", bytemuck::cast_slice(&[key[0], key[1], j, 0]), STORAGE);
        let bytes = (6 * count.max(1) as usize * std::mem::size_of::<T>()) as u64;
        let out_buf = self.buffer("draws", bytes, STORAGE);
        let bind = self.bind_group([&uniform_buf, &dummy, &state_buf, &dummy, &out_buf, &keys_buf]);
        let groups = count.div_ceil(WORKGROUP);
        let [v] = self.submit::<T, 1>(
            "rng_check",
            &bind,
            &[(pipeline, 0, groups)],
            [("draws readback", &out_buf, bytes)],
        )?;
        let word = |lo: T, hi: T| lo.to_f64() as u32 | (hi.to_f64() as u32) << 16;
        Ok(v.chunks(6)
            .take(count as usize)
            .map(|c| ([word(c[0], c[1]), word(c[2], c[3])], [c[4].to_f64(), c[5].to_f64()]))
            .collect())
    }
}
