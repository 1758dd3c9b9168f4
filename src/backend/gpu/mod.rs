//! The GPU backend: WGSL compute shaders through wgpu, one invocation per ring, f32 state.
//!
//! Instance, adapter, device, bind-group layout and pipelines (one pair per ring size and
//! topology) are built once; a scan uploads parameters and initial states per batch of rings,
//! chains dispatches of at most [`CHUNK_STEPS`] RK4 steps (lavapipe silently stops an
//! invocation after 65,535 loop iterations; real drivers have watchdogs), and reads back only
//! the per-chunk partial sums of the observables, which the host adds up in f64.

pub mod wgsl;

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, RwLock};

use crate::error::Error;
use crate::grid::Grid;
use crate::integration::{
    initial_state, lock_in_table, step, window_start, Integration, DIVERGENCE_BOUND,
};
use crate::model::{Coupling, DriveTable, Physical, RingParams};
use crate::observables::{self, Observables, Sums};

/// RK4 steps per dispatch, well under lavapipe's 65,535 loop iterations per invocation.
pub const CHUNK_STEPS: u64 = 2048;
/// Invocations per workgroup; keep in sync with `@workgroup_size` in shaders/ring.wgsl.
const WORKGROUP: u32 = 64;
/// Largest batch of rings per submission.
const MAX_BATCH: usize = 1 << 20;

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

/// One dispatch of the run plan: `steps` steps from global step `start`; measuring chunks
/// write their sums to slot `slot` and belong to measurement window `window`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    pub start: u64,
    pub steps: u64,
    /// `Some((slot, window))` for a measuring chunk.
    pub measure: Option<(u32, usize)>,
}

/// Split a run into dispatches: the transient, then each measurement window, in chunks of at
/// most [`CHUNK_STEPS`] steps; no chunk straddles two windows.
pub fn pieces(plan: &Integration) -> Vec<Piece> {
    let p = plan.steps_per_period as u64;
    let mut spans = vec![(plan.transient_periods * p, None)];
    for w in 0..plan.windows as u64 {
        let periods = window_start(plan, w + 1) - window_start(plan, w);
        spans.push((periods * p, Some(w as usize)));
    }
    // Whole periods per chunk where a period fits, so that every period of the window is
    // compared with the next inside one dispatch (`period_error`).
    let chunk = if p <= CHUNK_STEPS { CHUNK_STEPS / p * p } else { CHUNK_STEPS };
    let mut out = Vec::new();
    let (mut start, mut slot) = (0u64, 0u32);
    for (len, window) in spans {
        let end = start + len;
        while start < end {
            let steps = chunk.min(end - start);
            let measure = window.map(|h| {
                slot += 1;
                (slot - 1, h)
            });
            out.push(Piece { start, steps, measure });
            start += steps;
        }
    }
    out
}

struct Pipelines {
    transient: wgpu::ComputePipeline,
    measure: wgpu::ComputePipeline,
    variational: wgpu::ComputePipeline,
    /// The noise generator alone, for the tests (noisy shaders only).
    rng_check: Option<wgpu::ComputePipeline>,
}

/// What selects a shader: ring size, topology, noise.
type ShaderKey = (usize, Coupling, bool);

/// A wgpu device ready to integrate rings.
pub struct GpuBackend {
    /// The `--adapter` choice, to open the same adapter again after a lost device.
    adapter: Option<String>,
    /// The adapter's info (a device opened again is on the same adapter).
    info: wgpu::AdapterInfo,
    /// The open device; replaced by [`GpuBackend::recover`] when the device was lost.
    context: RwLock<Arc<Context>>,
    /// Set once the device failed twice: the rest of the run goes to the CPU.
    failed: AtomicBool,
    /// What went wrong with the device, for stderr and the manifest.
    warnings: Mutex<Vec<String>>,
}

/// One opened device with its layouts and compiled pipelines.
struct Context {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    limits: wgpu::Limits,
    layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    pipelines: Mutex<HashMap<ShaderKey, Arc<Pipelines>>>,
    /// Read-backs so far, shared by every device opened for this backend, and the fault
    /// `GYROSCAN_INJECT_GPU_FAULT` asks for (tests only).
    read_backs: Arc<AtomicUsize>,
    fault: Option<Fault>,
    /// A device error no error scope caught (out of memory, a validation error of a buffer):
    /// wgpu's default is to panic; gyroscan records it and fails the chunk at its next
    /// read-back instead.
    uncaptured: Arc<Mutex<Option<String>>>,
    /// Why the device was lost, once it was.
    lost: Arc<Mutex<Option<String>>>,
}

/// An injected device fault, for testing the recovery (`GYROSCAN_INJECT_GPU_FAULT`; read-backs
/// are counted from 0 over the whole run):
/// - `once:K`: read-back number K fails to map; `after:K`: every one from K on;
/// - `oom:K`: just before read-back K the device is asked for a buffer larger than it can
///   hold, an error that takes the uncaptured-error path of a real out-of-memory error;
/// - `lost:K`: the device is destroyed just before read-back K (a lost device).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Fault {
    Once(usize),
    After(usize),
    OutOfMemory(usize),
    Lost(usize),
}

impl Fault {
    fn from_env() -> Option<Fault> {
        let v = std::env::var("GYROSCAN_INJECT_GPU_FAULT").ok()?;
        let (mode, k) = v.split_once(':')?;
        let k = k.parse().ok()?;
        match mode {
            "once" => Some(Fault::Once(k)),
            "after" => Some(Fault::After(k)),
            "oom" => Some(Fault::OutOfMemory(k)),
            "lost" => Some(Fault::Lost(k)),
            _ => None,
        }
    }
}

fn rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

/// "NAME (API, device type)" of an adapter.
pub fn describe_adapter(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
}

impl GpuBackend {
    /// The best adapter that can run compute shaders (discrete GPU first, software last), or the
    /// first whose name contains `adapter` (case-insensitive). `WGPU_BACKEND` limits the APIs.
    pub fn new(adapter: Option<&str>) -> Result<GpuBackend, Error> {
        let context = Context::open(adapter, Arc::new(AtomicUsize::new(0)), Fault::from_env())?;
        Ok(GpuBackend {
            adapter: adapter.map(String::from),
            info: context.info.clone(),
            context: RwLock::new(Arc::new(context)),
            failed: AtomicBool::new(false),
            warnings: Mutex::new(Vec::new()),
        })
    }

    fn context(&self) -> Arc<Context> {
        self.context.read().unwrap().clone()
    }

    /// After a failure: if the device was lost, open the adapter again (the compiled pipelines
    /// go with the old device). Says what it did, for the warnings.
    pub fn recover(&self) -> Result<Option<String>, Error> {
        let old = self.context();
        let Some(why) = old.lost.lock().unwrap().clone() else { return Ok(None) };
        let fresh = Context::open(self.adapter.as_deref(), old.read_backs.clone(), old.fault)?;
        *self.context.write().unwrap() = Arc::new(fresh);
        Ok(Some(format!("the device was lost ({why}); opened {} again", self.info.name)))
    }

    /// Record a device problem (printed by the caller, kept for the manifest).
    pub fn warn(&self, message: String) {
        self.warnings.lock().unwrap().push(message);
    }

    /// The device problems of this run so far.
    pub fn warnings(&self) -> Vec<String> {
        self.warnings.lock().unwrap().clone()
    }

    /// Whether the device failed for good (the rest goes to the CPU).
    pub fn has_failed(&self) -> bool {
        self.failed.load(Ordering::Relaxed)
    }

    pub fn mark_failed(&self) {
        self.failed.store(true, Ordering::Relaxed)
    }

    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    pub fn describe(&self) -> String {
        format!("gpu {} (f32)", describe_adapter(&self.info))
    }

    /// Observables of points `range` of `grid` (one run each, from the grid's start), in grid
    /// order.
    pub fn run(
        &self,
        grid: &Grid,
        range: std::ops::Range<usize>,
    ) -> Result<Vec<Observables>, Error> {
        let models: Vec<Physical> = range.map(|i| grid.point(i).model).collect();
        let states: Vec<Vec<f64>> = models
            .iter()
            .map(|m| initial_state(m, &grid.integration, grid.initial.as_ref()))
            .collect();
        self.run_rings(&grid.integration, &models, &states)
    }

    /// Integrate `models` from `states`, in order: the rings of each ring size, topology and
    /// noise (one shader each) in batches, put back in order.
    pub fn run_rings(
        &self,
        integration: &Integration,
        models: &[Physical],
        states: &[Vec<f64>],
    ) -> Result<Vec<Observables>, Error> {
        self.context().run_rings(integration, models, states)
    }

    /// Monodromy matrices (column-major, 4N × 4N, f32 arithmetic) of `models` (one ring size
    /// and topology) over one drive period from their dimensionless `states` (at a period
    /// start), one invocation per column. Keep in sync with `monodromy` in src/floquet.rs.
    pub fn monodromies(
        &self,
        models: &[Physical],
        integration: &Integration,
        states: &[&[f64]],
    ) -> Result<Vec<Vec<f32>>, Error> {
        self.context().monodromies(models, integration, states)
    }

    /// The first `count` draws (step k = 0..count, gyroscope `j`) of the noise stream `key`, as
    /// the shaders compute them: the two random words and their two normals (`rng_check` in
    /// shaders/noise.wgsl), for comparing with [`crate::model::noise`].
    pub fn noise_draws(&self, key: [u32; 2], j: u32, count: u32) -> Result<Vec<NoiseDraw>, Error> {
        self.context().noise_draws(key, j, count)
    }
}

impl Context {
    fn open(
        adapter: Option<&str>,
        read_backs: Arc<AtomicUsize>,
        fault: Option<Fault>,
    ) -> Result<Context, Error> {
        let backends = wgpu::Backends::all().with_env();
        let instance = wgpu::Instance::new(
            wgpu::InstanceDescriptor {
                backends,
                ..wgpu::InstanceDescriptor::new_without_display_handle()
            }
            .with_env(),
        );
        let mut adapters: Vec<wgpu::Adapter> =
            pollster::block_on(instance.enumerate_adapters(backends))
                .into_iter()
                .filter(|a| {
                    a.get_downlevel_capabilities()
                        .flags
                        .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
                })
                .collect();
        if adapters.is_empty() {
            return Err(Error::Backend(
                "no GPU adapter with compute shaders found (on Linux without a GPU, install Mesa's \
                 lavapipe: apt-get install mesa-vulkan-drivers libvulkan1)"
                    .into(),
            ));
        }
        adapters.sort_by_key(|a| rank(a.get_info().device_type));
        let chosen = match adapter {
            None => adapters.swap_remove(0),
            Some(want) => {
                let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
                let i = names.iter().position(|n| n.to_lowercase().contains(&want.to_lowercase()));
                match i {
                    Some(i) => adapters.swap_remove(i),
                    None => {
                        return Err(Error::Usage(format!(
                            "--adapter {want}: no adapter's name contains it; adapters here: {}",
                            names.join(", ")
                        )))
                    }
                }
            }
        };
        let info = chosen.get_info();
        let limits = chosen.limits();
        let (device, queue) = pollster::block_on(chosen.request_device(&wgpu::DeviceDescriptor {
            label: Some("gyroscan"),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| Error::Backend(format!("{}: cannot open the device: {e}", info.name)))?;

        let storage = |binding, read_only| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let layout =
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("ring"),
                entries: &[
                    wgpu::BindGroupLayoutEntry {
                        binding: 0,
                        visibility: wgpu::ShaderStages::COMPUTE,
                        ty: wgpu::BindingType::Buffer {
                            ty: wgpu::BufferBindingType::Uniform,
                            has_dynamic_offset: true,
                            min_binding_size: wgpu::BufferSize::new(
                                std::mem::size_of::<Chunk>() as u64
                            ),
                        },
                        count: None,
                    },
                    storage(1, true),
                    storage(2, false),
                    storage(3, true),
                    storage(4, false),
                    storage(5, true),
                ],
            });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("ring"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let uncaptured = Arc::new(Mutex::new(None));
        let slot = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            slot.lock().unwrap().get_or_insert_with(|| e.to_string());
        }));
        let lost = Arc::new(Mutex::new(None));
        let slot = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            let why = if message.is_empty() {
                format!("{reason:?}")
            } else {
                format!("{reason:?}: {message}")
            };
            slot.lock().unwrap().get_or_insert(why);
        });
        Ok(Context {
            device,
            queue,
            info,
            limits,
            layout,
            pipeline_layout,
            pipelines: Mutex::new(HashMap::new()),
            read_backs,
            fault,
            uncaptured,
            lost,
        })
    }

    fn pipelines(&self, key: ShaderKey) -> Result<Arc<Pipelines>, Error> {
        let (n, coupling, noisy) = key;
        let mut cache = self.pipelines.lock().unwrap();
        if let Some(p) = cache.get(&key) {
            return Ok(p.clone());
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        // Naga's bounds clamps stay on: dropping them (create_shader_module_trusted) made no
        // measurable difference on lavapipe (1.0-1.2e8 ring-steps/s either way, N = 3).
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("ring.wgsl"),
            source: wgpu::ShaderSource::Wgsl(wgsl::generate(n, coupling, noisy).into()),
        });
        let make = |entry: &str| {
            self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&self.pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let p = Pipelines {
            transient: make("transient"),
            measure: make("measure"),
            variational: make("variational"),
            rng_check: noisy.then(|| make("rng_check")),
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Backend(format!("ring shader for N = {n} does not compile: {e}")));
        }
        let p = Arc::new(p);
        cache.insert(key, p.clone());
        Ok(p)
    }

    /// Largest number of rings per submission that the device's buffer limits allow.
    fn batch_size(&self, n: usize, slots: usize) -> usize {
        let per_ring = 4
            * (slots * wgsl::sums_len(n))
                .max(wgsl::params_len(n, true))
                .max(wgsl::state_len(n, true));
        let max =
            self.limits.max_storage_buffer_binding_size.min(self.limits.max_buffer_size) as usize;
        let by_dispatch =
            self.limits.max_compute_workgroups_per_dimension as usize * WORKGROUP as usize;
        (max / per_ring.max(1)).min(by_dispatch).min(MAX_BATCH).max(1)
    }

    fn run_rings(
        &self,
        integration: &Integration,
        models: &[Physical],
        states: &[Vec<f64>],
    ) -> Result<Vec<Observables>, Error> {
        let groups = super::groups(
            models.iter().map(|m| -> ShaderKey { (m.n, m.coupling, m.noise_d > 0.0) }),
        );
        let plan = pieces(integration);
        let slots = plan.iter().filter(|p| p.measure.is_some()).count();
        let mut out: Vec<Option<Observables>> = vec![None; models.len()];
        for (key, index) in groups {
            let pipelines = self.pipelines(key)?;
            let batch = self.batch_size(key.0, slots);
            for part in index.chunks(batch) {
                let ms: Vec<Physical> = part.iter().map(|&i| models[i].clone()).collect();
                let ss: Vec<&[f64]> = part.iter().map(|&i| &states[i][..]).collect();
                let rows = self.run_batch(integration, &ms, &ss, &pipelines, &plan, slots)?;
                for (&i, o) in part.iter().zip(rows) {
                    out[i] = Some(o);
                }
            }
        }
        Ok(out.into_iter().map(|o| o.expect("every ring is in one group")).collect())
    }

    fn run_batch(
        &self,
        integration: &Integration,
        models: &[Physical],
        states: &[&[f64]],
        pipelines: &Pipelines,
        plan: &[Piece],
        slots: usize,
    ) -> Result<Vec<Observables>, Error> {
        let n = models[0].n;
        let rings = models.len();
        let p = integration.steps_per_period as u64;
        let noisy = pipelines.rng_check.is_some();
        let (sl, ul) = (wgsl::state_len(n, noisy), wgsl::sums_len(n));

        let params = pack_params(models, integration, noisy);
        let mut state = vec![0f32; rings * sl];
        let mut keys = vec![0u32; 2 * rings];
        let mut scales = Vec::with_capacity(rings);
        for (r, model) in models.iter().enumerate() {
            for (d, v) in state[r * sl..r * sl + 4 * n].iter_mut().zip(states[r]) {
                *d = *v as f32;
            }
            if let Some(noise) = ring_noise(model, integration) {
                state[r * sl + 4 * n + 1..r * sl + 5 * n + 1].copy_from_slice(&noise.start(n));
                keys[2 * r..2 * r + 2].copy_from_slice(&noise.key);
            }
            scales.push(model.scales());
        }
        let drive = drive_values(integration);

        let align = self.limits.min_uniform_buffer_offset_alignment.max(32) as usize;
        let mut uniforms = vec![0u8; align * plan.len()];
        for (k, piece) in plan.iter().enumerate() {
            let c = Chunk {
                rings: rings as u32,
                steps: piece.steps as u32,
                phase0: (piece.start % p) as u32,
                steps_per_period: p as u32,
                bound: DIVERGENCE_BOUND as f32,
                slot: piece.measure.map_or(0, |m| m.0),
                step0: piece.start as u32,
                _pad: 0,
            };
            uniforms[k * align..k * align + std::mem::size_of::<Chunk>()]
                .copy_from_slice(bytemuck::bytes_of(&c));
        }

        let dev = &self.device;
        let init = |label, contents: &[u8], usage| self.upload(label, contents, usage);
        let storage = wgpu::BufferUsages::STORAGE;
        let copy_src = wgpu::BufferUsages::COPY_SRC;
        let uniform_buf = init("chunks", &uniforms, wgpu::BufferUsages::UNIFORM);
        let params_buf = init("params", bytemuck::cast_slice(&params), storage);
        let state_buf = init("state", bytemuck::cast_slice(&state), storage | copy_src);
        let drive_buf = init("drive", bytemuck::cast_slice(&drive), storage);
        let keys_buf = init("keys", bytemuck::cast_slice(&keys), storage);
        let sums_bytes = (slots.max(1) * rings * ul * 4) as u64;
        let sums_buf = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("sums"),
            size: sums_bytes,
            usage: storage | copy_src,
            mapped_at_creation: false,
        });
        let state_bytes = (rings * sl * 4) as u64;
        let sums_read = self.readback_buffer("sums readback", sums_bytes);
        let state_read = self.readback_buffer("state readback", state_bytes);

        let bind = self.bind_group([
            &uniform_buf,
            &params_buf,
            &state_buf,
            &drive_buf,
            &sums_buf,
            &keys_buf,
        ]);

        let mut encoder =
            dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("scan") });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("ring chunks"),
                timestamp_writes: None,
            });
            let groups = (rings as u32).div_ceil(WORKGROUP);
            for (k, piece) in plan.iter().enumerate() {
                let pipeline =
                    if piece.measure.is_some() { &pipelines.measure } else { &pipelines.transient };
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, &bind, &[(k * align) as u32]);
                pass.dispatch_workgroups(groups, 1, 1);
            }
        }
        encoder.copy_buffer_to_buffer(&sums_buf, 0, &sums_read, 0, sums_bytes);
        encoder.copy_buffer_to_buffer(&state_buf, 0, &state_read, 0, state_bytes);
        let scope = dev.push_error_scope(wgpu::ErrorFilter::Validation);
        self.queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Backend(format!("{}: dispatch rejected: {e}", self.info.name)));
        }
        let sums = self.read_back(&sums_read)?;
        let state = self.read_back(&state_read)?;

        let counts: Vec<u64> =
            plan.iter().filter(|p| p.measure.is_some()).map(|p| p.steps).collect();
        let windows: Vec<usize> = plan.iter().filter_map(|p| p.measure.map(|m| m.1)).collect();
        Ok((0..rings)
            .map(|r| {
                let flag = state[r * sl + 4 * n];
                if flag != 0.0 {
                    return observables::diverged(n, flag as u64);
                }
                let mut per_window = vec![Sums::new(n); integration.windows as usize];
                for slot in 0..slots {
                    let o = (slot * rings + r) * ul;
                    add_partial(&mut per_window[windows[slot]], &sums[o..o + ul], counts[slot]);
                }
                let end = state[r * sl..r * sl + 4 * n].iter().map(|&v| v as f64).collect();
                observables::finish(&per_window, &scales[r], end)
            })
            .collect())
    }

    fn monodromies(
        &self,
        models: &[Physical],
        integration: &Integration,
        states: &[&[f64]],
    ) -> Result<Vec<Vec<f32>>, Error> {
        let Some(first) = models.first() else { return Ok(Vec::new()) };
        let dim = 4 * first.n;
        let pipelines = self.pipelines((first.n, first.coupling, false))?;
        let max =
            self.limits.max_storage_buffer_binding_size.min(self.limits.max_buffer_size) as usize;
        let by_dispatch =
            self.limits.max_compute_workgroups_per_dimension as usize * WORKGROUP as usize / dim;
        let batch = (max / (4 * dim * dim)).min(by_dispatch).min(MAX_BATCH).max(1);
        let mut out = Vec::with_capacity(models.len());
        for (m, s) in models.chunks(batch).zip(states.chunks(batch)) {
            out.extend(self.monodromy_batch(m, integration, s, &pipelines.variational)?);
        }
        Ok(out)
    }

    fn monodromy_batch(
        &self,
        models: &[Physical],
        integration: &Integration,
        states: &[&[f64]],
        pipeline: &wgpu::ComputePipeline,
    ) -> Result<Vec<Vec<f32>>, Error> {
        let n = models[0].n;
        let (dim, sl, rings) = (4 * n, wgsl::state_len(n, false), models.len());
        let mut state = vec![0f32; rings * sl];
        for (r, s) in states.iter().enumerate() {
            for (d, v) in state[r * sl..r * sl + dim].iter_mut().zip(s.iter()) {
                *d = *v as f32;
            }
        }
        let chunk = Chunk {
            rings: rings as u32,
            steps: integration.steps_per_period,
            phase0: 0,
            steps_per_period: integration.steps_per_period,
            bound: DIVERGENCE_BOUND as f32,
            slot: 0,
            step0: 0,
            _pad: 0,
        };
        let dev = &self.device;
        let init = |label, contents: &[u8], usage| self.upload(label, contents, usage);
        let storage = wgpu::BufferUsages::STORAGE;
        let uniform_buf = init("chunk", bytemuck::bytes_of(&chunk), wgpu::BufferUsages::UNIFORM);
        let params_buf =
            init("params", bytemuck::cast_slice(&pack_params(models, integration, false)), storage);
        let state_buf = init("state", bytemuck::cast_slice(&state), storage);
        let drive_buf = init("drive", bytemuck::cast_slice(&drive_values(integration)), storage);
        let bytes = (rings * dim * dim * 4) as u64;
        let out_buf = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("monodromy"),
            size: bytes,
            usage: storage | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let read = self.readback_buffer("monodromy readback", bytes);
        let keys_buf = init("keys", bytemuck::cast_slice(&[0u32; 2]), storage);
        let bind = self.bind_group([
            &uniform_buf,
            &params_buf,
            &state_buf,
            &drive_buf,
            &out_buf,
            &keys_buf,
        ]);
        let mut encoder =
            dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("floquet") });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("variational"),
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &bind, &[0]);
            pass.dispatch_workgroups(((rings * dim) as u32).div_ceil(WORKGROUP), 1, 1);
        }
        encoder.copy_buffer_to_buffer(&out_buf, 0, &read, 0, bytes);
        let scope = dev.push_error_scope(wgpu::ErrorFilter::Validation);
        self.queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Backend(format!("{}: dispatch rejected: {e}", self.info.name)));
        }
        let m = self.read_back(&read)?;
        Ok(m.chunks(dim * dim).map(|c| c.to_vec()).collect())
    }

    fn noise_draws(&self, key: [u32; 2], j: u32, count: u32) -> Result<Vec<NoiseDraw>, Error> {
        let pipelines = self.pipelines((2, Coupling::Bidirectional, true))?;
        let pipeline = pipelines.rng_check.as_ref().expect("a noisy shader has rng_check");
        let chunk = Chunk { rings: count, ..bytemuck::Zeroable::zeroed() };
        let storage = wgpu::BufferUsages::STORAGE;
        let uniform_buf =
            self.upload("chunk", bytemuck::bytes_of(&chunk), wgpu::BufferUsages::UNIFORM);
        let dummy = self.upload("unused", &[0u8; 16], storage);
        let state_buf = self.upload("unused state", &[0u8; 16], storage);
        let keys_buf = self.upload("keys", bytemuck::cast_slice(&[key[0], key[1], j, 0]), storage);
        let bytes = (6 * count.max(1) as usize * 4) as u64;
        let out_buf = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("draws"),
            size: bytes,
            usage: storage | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let read = self.readback_buffer("draws readback", bytes);
        let bind = self.bind_group([&uniform_buf, &dummy, &state_buf, &dummy, &out_buf, &keys_buf]);
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("rng") });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("rng_check"),
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &bind, &[0]);
            pass.dispatch_workgroups(count.div_ceil(WORKGROUP), 1, 1);
        }
        encoder.copy_buffer_to_buffer(&out_buf, 0, &read, 0, bytes);
        self.queue.submit([encoder.finish()]);
        let v = self.read_back(&read)?;
        let word = |lo: f32, hi: f32| lo as u32 | (hi as u32) << 16;
        Ok(v.chunks(6)
            .take(count as usize)
            .map(|c| ([word(c[0], c[1]), word(c[2], c[3])], [c[4], c[5]]))
            .collect())
    }

    /// A buffer holding `contents`.
    fn upload(&self, label: &str, contents: &[u8], usage: wgpu::BufferUsages) -> wgpu::Buffer {
        use wgpu::util::DeviceExt;
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage,
        })
    }

    /// A mappable buffer to copy results into for [`GpuBackend::read_back`].
    fn readback_buffer(&self, label: &str, size: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// The bind group of `[uniform, params, state, drive, sums, keys]` (bindings 0 to 5).
    fn bind_group(&self, buffers: [&wgpu::Buffer; 6]) -> wgpu::BindGroup {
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

    fn read_back(&self, buffer: &wgpu::Buffer) -> Result<Vec<f32>, Error> {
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
        let slice = buffer.slice(..);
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
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| failed("waiting for the GPU failed", &e))?;
        rx.recv()
            .map_err(|e| failed("buffer map lost", &e))?
            .map_err(|e| failed("cannot read results back", &e))?;
        let view = slice.get_mapped_range().map_err(|e| failed("cannot read results back", &e))?;
        let data = bytemuck::cast_slice::<u8, f32>(&view).to_vec();
        drop(view);
        buffer.unmap();
        Ok(data)
    }
}

fn injected(adapter: &str, what: &str, call: usize) -> Error {
    Error::Backend(format!(
        "{adapter}: {what} (fault injected by GYROSCAN_INJECT_GPU_FAULT at read-back {call})"
    ))
}

/// The f32 noise of a model's ring, as the host uploads it and the f32 mirror uses it.
fn ring_noise(model: &Physical, integration: &Integration) -> Option<crate::model::Noise<f32>> {
    let ring: RingParams<f32> = model.ring();
    model.noise(&ring, step(&ring, integration))
}

/// Parameters of `models` as the shader reads them (see `wgsl::params_len`).
fn pack_params(models: &[Physical], integration: &Integration, noisy: bool) -> Vec<f32> {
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
        dst[5 * n + 1] = step(&ring, integration) as f32;
        if let Some(noise) = ring_noise(model, integration).filter(|_| noisy) {
            dst[5 * n + 2..6 * n + 2].copy_from_slice(&noise.gain);
            dst[6 * n + 2] = noise.decay;
            dst[6 * n + 3] = noise.kick;
        }
    }
    params
}

/// The model's drive table with its wrap-around entry (sin 2π = sin 0), then cos θ_k.
fn drive_values(integration: &Integration) -> Vec<f32> {
    let mut drive = DriveTable::<f32>::new(integration.steps_per_period as usize).sin_half;
    drive.push(drive[0]);
    drive.extend(lock_in_table(integration.steps_per_period).iter().map(|&(_, c)| c as f32));
    drive
}

/// Add one chunk's partial sums (laid out as in shaders/ring.wgsl) to a window's f64 sums.
fn add_partial(s: &mut Sums, part: &[f32], count: u64) {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pieces_cover_the_run_without_straddling_windows() {
        let plan =
            Integration { transient_periods: 100, measure_periods: 65, ..Integration::default() };
        let ps = pieces(&plan);
        let p = 64;
        assert_eq!(ps.iter().map(|x| x.steps).sum::<u64>(), 165 * p);
        for w in ps.windows(2) {
            assert_eq!(w[0].start + w[0].steps, w[1].start);
        }
        assert!(ps.iter().all(|x| x.steps <= CHUNK_STEPS));
        let odd = Integration { steps_per_period: 100, ..plan.clone() };
        assert!(pieces(&odd).iter().all(|x| x.start % 100 == 0 && x.steps % 100 == 0));
        let first_half_end = (100 + 32) * p;
        for x in &ps {
            match x.measure {
                None => assert!(x.start + x.steps <= 100 * p),
                Some((_, 0)) => assert!(x.start >= 100 * p && x.start + x.steps <= first_half_end),
                Some((_, _)) => assert!(x.start >= first_half_end),
            }
        }
        let slots: Vec<u32> = ps.iter().filter_map(|x| x.measure.map(|m| m.0)).collect();
        assert_eq!(slots, (0..slots.len() as u32).collect::<Vec<_>>());
        // Seven windows of 65 periods: starts at 0, 9, 18, 27, 37, 46, 55 (then 65).
        let seven = Integration { windows: 7, ..plan.clone() };
        for x in pieces(&seven) {
            if let Some((_, w)) = x.measure {
                let (a, b) = (window_start(&seven, w as u64), window_start(&seven, w as u64 + 1));
                assert!(x.start >= (100 + a) * p && x.start + x.steps <= (100 + b) * p, "{x:?}");
            }
        }
        assert_eq!(window_start(&seven, 4), 37);
    }
}
