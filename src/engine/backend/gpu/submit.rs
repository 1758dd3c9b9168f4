//! The device plumbing every batch goes through: buffers kept across batches by role (grown
//! when a batch needs more, dropped after a failure), one compute pass encoded and submitted
//! without waiting ([`Context::launch`]), its outputs read back once its own submission is
//! done ([`Context::land`]), with the pass's timestamps where the adapter has them.

use std::sync::atomic::Ordering;

use crate::error::Error;

use super::context::Context;
use super::fault::{injected, Fault};
use super::layout::{Chunk, GpuFloat};

/// Buffer usages of the kept buffers (see [`Context::buffer`]).
pub(super) const UNIFORM: wgpu::BufferUsages =
    wgpu::BufferUsages::UNIFORM.union(wgpu::BufferUsages::COPY_DST);
pub(super) const STORAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_SRC)
    .union(wgpu::BufferUsages::COPY_DST);
const READBACK: wgpu::BufferUsages =
    wgpu::BufferUsages::MAP_READ.union(wgpu::BufferUsages::COPY_DST);
const TIMESTAMPS: wgpu::BufferUsages =
    wgpu::BufferUsages::QUERY_RESOLVE.union(wgpu::BufferUsages::COPY_SRC);

/// One dispatch of a pass: pipeline, offset into the uniform buffer, workgroups.
pub(super) type Dispatch<'a> = (&'a wgpu::ComputePipeline, u32, u32);

/// The roles of the resolved timestamps and of their read-back, per submission in flight.
const TIMESTAMP_ROLES: [[&str; 2]; 2] =
    [["timestamps", "timestamps readback"], ["timestamps 1", "timestamps readback 1"]];

/// A submission not read back yet: its index, its outputs' read-back buffers and sizes, and
/// its timestamps' read-back buffer.
pub(super) struct Launched<const K: usize> {
    submission: wgpu::SubmissionIndex,
    reads: [(wgpu::Buffer, u64); K],
    times: Option<wgpu::Buffer>,
}

/// Block until `submission` is done (and its map callbacks have run), whatever was submitted
/// after it.
fn wait_for(submission: &wgpu::SubmissionIndex) -> wgpu::PollType {
    wgpu::PollType::Wait { submission_index: Some(submission.clone()), timeout: None }
}

impl Context {
    /// The one encode-submit-read-back sequence: [`Context::launch`], then
    /// [`Context::land`].
    pub(super) fn submit<T: GpuFloat, const K: usize>(
        &self,
        label: &str,
        bind: &wgpu::BindGroup,
        dispatches: &[Dispatch],
        outputs: [(&'static str, &wgpu::Buffer, u64); K],
    ) -> Result<[Vec<T>; K], Error> {
        let launched = self.launch(label, bind, dispatches, outputs, 0)?;
        Ok(self.land::<T, K>(&launched)?.0)
    }

    /// Encode and submit `dispatches` (pipeline, offset into the uniform buffer, workgroups)
    /// over `bind` in one compute pass, then copies of the first `size` bytes of each of
    /// `outputs` (role of its read-back buffer, buffer, size) into mappable buffers; returns
    /// without waiting. `set` (0 or 1) picks the pass's timestamp queries and their buffers,
    /// so that two submissions can be in flight ([`Context::run_rings`]). A submission the
    /// device rejects is an error; after any error the kept buffers are dropped, so that a
    /// retry starts from fresh ones.
    pub(super) fn launch<const K: usize>(
        &self,
        label: &str,
        bind: &wgpu::BindGroup,
        dispatches: &[Dispatch],
        outputs: [(&'static str, &wgpu::Buffer, u64); K],
        set: usize,
    ) -> Result<Launched<K>, Error> {
        let run = || -> Result<Launched<K>, Error> {
            let reads = outputs.map(|(role, _, size)| (self.buffer(role, size, READBACK), size));
            let mut encoder = self
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
            let first = 2 * set as u32;
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some(label),
                    timestamp_writes: self.timestamps.as_ref().map(|(queries, _)| {
                        wgpu::ComputePassTimestampWrites {
                            query_set: queries,
                            beginning_of_pass_write_index: Some(first),
                            end_of_pass_write_index: Some(first + 1),
                        }
                    }),
                });
                for &(pipeline, offset, groups) in dispatches {
                    pass.set_pipeline(pipeline);
                    pass.set_bind_group(0, bind, &[offset]);
                    pass.dispatch_workgroups(groups, 1, 1);
                }
            }
            for ((_, source, size), (read, _)) in outputs.iter().zip(&reads) {
                encoder.copy_buffer_to_buffer(source, 0, read, 0, *size);
            }
            let times = self.timestamps.as_ref().map(|(queries, _)| {
                let [resolve_role, read_role] = TIMESTAMP_ROLES[set];
                let resolve = self.buffer(resolve_role, 16, TIMESTAMPS);
                let read = self.buffer(read_role, 16, READBACK);
                encoder.resolve_query_set(queries, first..first + 2, &resolve, 0);
                encoder.copy_buffer_to_buffer(&resolve, 0, &read, 0, 16);
                read
            });
            let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
            let submission = self.queue.submit([encoder.finish()]);
            if let Some(e) = pollster::block_on(scope.pop()) {
                return Err(Error::Backend(format!("{}: dispatch rejected: {e}", self.info.name)));
            }
            Ok(Launched { submission, reads, times })
        };
        self.dropping_buffers_on_error(run())
    }

    /// Wait for `launched`'s submission alone (not for any submitted after it) and read its
    /// outputs back ([`Context::read_back`]: a failed read-back is an error), with the
    /// seconds its compute pass took where the adapter has timestamp queries.
    pub(super) fn land<T: GpuFloat, const K: usize>(
        &self,
        launched: &Launched<K>,
    ) -> Result<([Vec<T>; K], Option<f64>), Error> {
        let run = || -> Result<([Vec<T>; K], Option<f64>), Error> {
            let mut out: [Vec<T>; K] = std::array::from_fn(|_| Vec::new());
            for (o, (read, size)) in out.iter_mut().zip(&launched.reads) {
                *o = self.read_back(read, *size, &launched.submission)?;
            }
            let mut seconds = None;
            if let (Some(read), Some((_, period))) = (&launched.times, &self.timestamps) {
                // After the read-backs above the submission is done: mapping waits for nothing.
                if let Some([start, end]) = self.timestamps_of(read, &launched.submission) {
                    let ns = (end.saturating_sub(start) as f64 * period) as u64;
                    self.kernel_ns.fetch_add(ns, Ordering::Relaxed);
                    seconds = Some(ns as f64 * 1e-9);
                }
            }
            Ok((out, seconds))
        };
        self.dropping_buffers_on_error(run())
    }

    /// `result`, the kept buffers dropped first if it is an error.
    fn dropping_buffers_on_error<R>(&self, result: Result<R, Error>) -> Result<R, Error> {
        if result.is_err() {
            self.buffers.lock().unwrap().clear();
        }
        result
    }

    /// The buffer kept for `role` across batches: at least `size` bytes with `usage`, replaced
    /// by a larger one when a batch needs more (storage buffers can also be copied from and
    /// written to, so that one buffer serves every use of a role).
    pub(super) fn buffer(
        &self,
        role: &'static str,
        size: u64,
        usage: wgpu::BufferUsages,
    ) -> wgpu::Buffer {
        let size = size.max(16).next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
        let mut kept = self.buffers.lock().unwrap();
        if let Some(b) = kept.get(role).filter(|b| b.size() >= size && b.usage() == usage) {
            return b.clone();
        }
        let b = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(role),
            size,
            usage,
            mapped_at_creation: false,
        });
        kept.insert(role, b.clone());
        b
    }

    /// [`Context::buffer`] for `role` with `contents` written at its start.
    pub(super) fn upload(
        &self,
        role: &'static str,
        contents: &[u8],
        usage: wgpu::BufferUsages,
    ) -> wgpu::Buffer {
        let b = self.buffer(role, contents.len() as u64, usage);
        self.queue.write_buffer(&b, 0, contents);
        b
    }

    /// The bind group of `[uniform, params, state, drive, sums, keys]` (bindings 0 to 5).
    pub(super) fn bind_group(&self, buffers: [&wgpu::Buffer; 6]) -> wgpu::BindGroup {
        let [uniform, params, state, drive, sums, keys] = buffers;
        fn entry(
            binding: u32,
            buffer: &wgpu::Buffer,
            size: Option<wgpu::BufferSize>,
        ) -> wgpu::BindGroupEntry<'_> {
            wgpu::BindGroupEntry {
                binding,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer,
                    offset: 0,
                    size,
                }),
            }
        }
        self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("ring"),
            layout: &self.layout,
            entries: &[
                entry(0, uniform, wgpu::BufferSize::new(std::mem::size_of::<Chunk>() as u64)),
                entry(1, params, None),
                entry(2, state, None),
                entry(3, drive, None),
                entry(4, sums, None),
                entry(5, keys, None),
            ],
        })
    }

    /// The two timestamps in the mappable `buffer` (ticks), or `None` where mapping fails (the
    /// timing is then left out, never the results).
    fn timestamps_of(
        &self,
        buffer: &wgpu::Buffer,
        submission: &wgpu::SubmissionIndex,
    ) -> Option<[u64; 2]> {
        let slice = buffer.slice(..16);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device.poll(wait_for(submission)).ok()?;
        rx.recv().ok()?.ok()?;
        let view = slice.get_mapped_range().ok()?;
        let t = bytemuck::cast_slice::<u8, u64>(&view);
        let out = [t[0], t[1]];
        drop(view);
        buffer.unmap();
        Some(out)
    }

    /// The first `size` bytes of a mappable `buffer`, once `submission` (the last that wrote
    /// it) is done.
    fn read_back<T: GpuFloat>(
        &self,
        buffer: &wgpu::Buffer,
        size: u64,
        submission: &wgpu::SubmissionIndex,
    ) -> Result<Vec<T>, Error> {
        let call = self.read_backs.fetch_add(1, Ordering::Relaxed);
        let name = &self.info.name;
        match self.fault {
            Some(Fault::Once(k)) if call == k => {
                return Err(injected(name, "buffer map failed", call))
            }
            Some(Fault::After(k)) if call >= k => {
                return Err(injected(name, "buffer map failed", call))
            }
            Some(Fault::OutOfMemory(k)) if call == k => {
                drop(self.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("injected fault"),
                    size: self.limits.max_buffer_size.saturating_add(1 << 20),
                    usage: wgpu::BufferUsages::STORAGE,
                    mapped_at_creation: false,
                }));
            }
            Some(Fault::Lost(k)) if call == k => self.device.destroy(),
            _ => {}
        }
        if let Some(e) = self.uncaptured.lock().unwrap().take() {
            return Err(Error::Backend(format!("{name}: device error: {e}")));
        }
        if let Some(why) = self.lost.lock().unwrap().clone() {
            return Err(Error::Backend(format!("{name}: device lost: {why}")));
        }
        let slice = buffer.slice(..size);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        let failed = |what: &str, e: &dyn std::fmt::Display| match self.lost.lock().unwrap().clone()
        {
            Some(why) => Error::Backend(format!("{name}: device lost: {why}")),
            None => Error::Backend(format!("{name}: {what}: {e}")),
        };
        self.device
            .poll(wait_for(submission))
            .map_err(|e| failed("waiting for the GPU failed", &e))?;
        rx.recv()
            .map_err(|e| failed("buffer map lost", &e))?
            .map_err(|e| failed("cannot read results back", &e))?;
        let view = slice.get_mapped_range().map_err(|e| failed("cannot read results back", &e))?;
        let data = bytemuck::cast_slice::<u8, T>(&view).to_vec();
        drop(view);
        buffer.unmap();
        Ok(data)
    }
}
