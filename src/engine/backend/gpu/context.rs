//! One opened device: adapter choice, device, bind-group layout and the cache of compiled
//! pipelines ([`super::pipelines`]), built once and reused by every batch.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use crate::error::Error;

use super::fault::Fault;
use super::layout::{Chunk, Layout, MAX_BATCH, WORKGROUP};
use super::pace::Pace;
use super::pipelines::{Pipelines, ShaderKey};
use super::wgsl::Precision;

/// One opened device with its layouts and compiled pipelines.
pub(super) struct Context {
    pub(super) device: wgpu::Device,
    pub(super) queue: wgpu::Queue,
    pub(super) info: wgpu::AdapterInfo,
    pub(super) limits: wgpu::Limits,
    pub(super) layout: wgpu::BindGroupLayout,
    pub(super) pipeline_layout: wgpu::PipelineLayout,
    pub(super) pipelines: Mutex<HashMap<ShaderKey, Arc<Pipelines>>>,
    /// Buffers kept across batches, by role (see `Context::buffer` in submit.rs), and the
    /// lock that lets one call at a time use them (a call's batches take two sets of roles,
    /// see `Context::run_group`).
    pub(super) buffers: Mutex<HashMap<&'static str, wgpu::Buffer>>,
    pub(super) busy: Mutex<()>,
    /// Read-backs so far, shared by every device opened for this backend, and the fault
    /// `GYROSCAN_INJECT_GPU_FAULT` asks for (tests only).
    pub(super) read_backs: Arc<AtomicUsize>,
    pub(super) fault: Option<Fault>,
    /// A device error no error scope caught (out of memory, a validation error of a buffer):
    /// wgpu's default is to panic; gyroscan records it and fails the chunk at its next
    /// read-back instead.
    pub(super) uncaptured: Arc<Mutex<Option<String>>>,
    /// Why the device was lost, once it was.
    pub(super) lost: Arc<Mutex<Option<String>>>,
    /// The float type of the shaders and buffers.
    pub(super) precision: Precision,
    /// Where the adapter has TIMESTAMP_QUERY: a query set of two timestamps (start and end of
    /// a compute pass) per submission in flight (two) and the nanoseconds per tick; the kernel
    /// time measured so far.
    pub(super) timestamps: Option<(wgpu::QuerySet, f64)>,
    pub(super) kernel_ns: AtomicU64,
    /// Batches of a scan in flight at once, 2 (the default) or 1, and the batches submitted
    /// while another was still in flight so far (see `Context::run_group`).
    pub(super) in_flight: AtomicUsize,
    pub(super) overlapped: AtomicUsize,
    /// Rings per batch steered to a dispatch duration ([`super::pace`]).
    pub(super) pace: Pace,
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

/// The adapters with compute shaders, of the native APIs (Vulkan, Metal, DX12) when any has
/// one, else of OpenGL: GL is not even initialized when a native API has an adapter, so Mesa's
/// start-up warnings (such as "XDG_RUNTIME_DIR is invalid") print once, not once per API.
/// `WGPU_BACKEND` narrows the APIs tried.
fn compute_adapters() -> Result<Vec<wgpu::Adapter>, Error> {
    let allowed = wgpu::Backends::all().with_env();
    for backends in [allowed & wgpu::Backends::PRIMARY, allowed & wgpu::Backends::SECONDARY] {
        if backends.is_empty() {
            continue;
        }
        let instance = wgpu::Instance::new(
            wgpu::InstanceDescriptor {
                backends,
                ..wgpu::InstanceDescriptor::new_without_display_handle()
            }
            .with_env(),
        );
        let adapters: Vec<wgpu::Adapter> =
            pollster::block_on(instance.enumerate_adapters(backends))
                .into_iter()
                .filter(|a| {
                    a.get_downlevel_capabilities()
                        .flags
                        .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
                })
                .collect();
        if !adapters.is_empty() {
            return Ok(adapters);
        }
    }
    Err(Error::Backend(
        "no GPU adapter with compute shaders found (on Linux without a GPU, install Mesa's \
         lavapipe: apt-get install mesa-vulkan-drivers libvulkan1)"
            .into(),
    ))
}

impl Context {
    pub(super) fn open(
        adapter: Option<&str>,
        precision: Precision,
        read_backs: Arc<AtomicUsize>,
        fault: Option<Fault>,
    ) -> Result<Context, Error> {
        let adapters = compute_adapters()?;
        let mut adapters = adapters;
        adapters.sort_by_key(|a| rank(a.get_info().device_type));
        let chosen = match adapter {
            None => adapters.swap_remove(0),
            Some(want) => {
                let i = adapters
                    .iter()
                    .position(|a| a.get_info().name.to_lowercase().contains(&want.to_lowercase()));
                match i {
                    Some(i) => adapters.swap_remove(i),
                    None => {
                        return Err(Error::NoSuchAdapter {
                            want: want.to_string(),
                            adapters: adapters
                                .iter()
                                .map(|a| describe_adapter(&a.get_info()))
                                .collect(),
                        })
                    }
                }
            }
        };
        let info = chosen.get_info();
        let limits = chosen.limits();
        let timing = chosen.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let required_features = match precision {
            Precision::F32 => wgpu::Features::empty(),
            Precision::F64 if chosen.features().contains(wgpu::Features::SHADER_F64) => {
                wgpu::Features::SHADER_F64
            }
            Precision::F64 => {
                return Err(Error::Backend(format!(
                    "{} has no SHADER_F64 (f64 arithmetic in shaders), so it cannot compute in f64: compute in f32 on it, or on the CPU (f64)",
                    describe_adapter(&info)
                )))
            }
        };
        let (device, queue) = pollster::block_on(chosen.request_device(&wgpu::DeviceDescriptor {
            label: Some("gyroscan"),
            required_features: match timing {
                true => required_features | wgpu::Features::TIMESTAMP_QUERY,
                false => required_features,
            },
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
        let hardware = info.device_type != wgpu::DeviceType::Cpu;
        let timestamps = timing.then(|| {
            let set = device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("pass timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count: 4,
            });
            (set, queue.get_timestamp_period() as f64)
        });
        Ok(Context {
            device,
            queue,
            info,
            limits,
            layout,
            pipeline_layout,
            pipelines: Mutex::new(HashMap::new()),
            buffers: Mutex::new(HashMap::new()),
            busy: Mutex::new(()),
            read_backs,
            fault,
            uncaptured,
            lost,
            precision,
            pace: Pace::new(hardware.then_some(super::pace::DISPATCH_TARGET)),
            timestamps,
            kernel_ns: AtomicU64::new(0),
            in_flight: AtomicUsize::new(2),
            overlapped: AtomicUsize::new(0),
        })
    }

    /// `work` and the seconds its compute passes took (timestamp queries), or its wall time
    /// where the adapter has none.
    pub(super) fn timed<R>(
        &self,
        work: impl FnOnce() -> Result<R, Error>,
    ) -> Result<(R, f64), Error> {
        let (start, before) = (std::time::Instant::now(), self.kernel_ns.load(Ordering::Relaxed));
        let r = work()?;
        let seconds = match self.timestamps {
            Some(_) => (self.kernel_ns.load(Ordering::Relaxed) - before) as f64 * 1e-9,
            None => start.elapsed().as_secs_f64(),
        };
        Ok((r, seconds))
    }

    /// Whether rings of `n` run one workgroup per ring on this adapter.
    pub(super) fn grouped(&self, n: usize) -> bool {
        super::group::grouped(n, self.info.device_type)
    }

    /// Rings (or tangent columns) one workgroup takes for rings of `n`: the dispatch limit on
    /// workgroups times this bounds a batch.
    pub(super) fn per_workgroup(&self, n: usize) -> usize {
        if self.grouped(n) {
            1
        } else {
            WORKGROUP as usize
        }
    }

    /// Largest number of rings per submission that the device's buffer limits allow.
    pub(super) fn batch_size(
        &self,
        n: usize,
        steps_per_period: u32,
        slots: usize,
        residuals: usize,
    ) -> usize {
        let per_ring = self.precision.bytes()
            * (slots * Layout::new(n, true).sums_len(steps_per_period) + residuals)
                .max(Layout::new(n, true).params_len())
                .max(Layout::new(n, true).state_len());
        let max =
            self.limits.max_storage_buffer_binding_size.min(self.limits.max_buffer_size) as usize;
        let by_dispatch =
            self.limits.max_compute_workgroups_per_dimension as usize * self.per_workgroup(n);
        (max / per_ring.max(1)).min(by_dispatch).clamp(1, MAX_BATCH)
    }
}
