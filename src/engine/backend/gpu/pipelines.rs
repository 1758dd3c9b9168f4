//! The compute pipelines of one ring size, topology and noise: the generated shader
//! ([`super::wgsl`]) compiled once per device and cached.

use std::sync::Arc;

use super::context::Context;
use super::layout::WORKGROUP;
use super::{group, wgsl};
use crate::error::Error;
use crate::physics::model::Coupling;

/// The entry points of one generated shader.
pub(super) struct Pipelines {
    pub(super) transient: wgpu::ComputePipeline,
    pub(super) measure: wgpu::ComputePipeline,
    pub(super) variational: wgpu::ComputePipeline,
    /// The noise generator alone, for the tests (noisy shaders only).
    pub(super) rng_check: Option<wgpu::ComputePipeline>,
    /// One workgroup per ring (src/engine/backend/gpu/group.rs) rather than one invocation.
    pub(super) per_ring: bool,
}

impl Pipelines {
    /// Workgroups of a dispatch over `items` rings (or rings × tangent columns).
    pub(super) fn workgroups(&self, items: usize) -> u32 {
        if self.per_ring {
            items as u32
        } else {
            (items as u32).div_ceil(WORKGROUP)
        }
    }
}

/// What selects a shader: ring size, topology, noise.
pub(super) type ShaderKey = (usize, Coupling, bool);

impl Context {
    /// The pipelines of `key`, compiled on first use.
    pub(super) fn pipelines(&self, key: ShaderKey) -> Result<Arc<Pipelines>, Error> {
        let (n, coupling, noisy) = key;
        let mut cache = self.pipelines.lock().unwrap();
        if let Some(p) = cache.get(&key) {
            return Ok(p.clone());
        }
        let per_ring = self.grouped(n);
        let source = if per_ring {
            group::generate(self.precision, n, coupling, noisy)
        } else {
            wgsl::generate_in(self.precision, n, coupling, noisy)
        };
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        // Naga's bounds clamps stay on: dropping them (create_shader_module_trusted) made no
        // measurable difference on lavapipe (1.0-1.2e8 ring-steps/s either way, N = 3).
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("ring.wgsl"),
            source: wgpu::ShaderSource::Wgsl(source.into()),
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
            per_ring,
        };
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Backend(format!("ring shader for N = {n} does not compile: {e}")));
        }
        let p = Arc::new(p);
        cache.insert(key, p.clone());
        Ok(p)
    }
}
