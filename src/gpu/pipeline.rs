//! Compute pipelines, one per [`Variant`], built inside error scopes and cached; the bind
//! group layout they all share.

use std::collections::HashMap;

use super::shaders::{integrator, Variant};
use crate::error::{Error, Result};

/// The pipelines of one device.
pub(crate) struct Pipelines {
    /// Layout of group 0: dispatch uniform, params, states, Poincare ring, progress counters.
    pub layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    cache: HashMap<Variant, wgpu::ComputePipeline>,
}

fn entry(binding: u32, ty: wgpu::BufferBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl Pipelines {
    pub fn new(device: &wgpu::Device) -> Pipelines {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("sweep.integrate.bind_group_layout"),
            entries: &[
                entry(0, wgpu::BufferBindingType::Uniform),
                entry(1, wgpu::BufferBindingType::Storage { read_only: true }),
                entry(2, wgpu::BufferBindingType::Storage { read_only: false }),
                entry(3, wgpu::BufferBindingType::Storage { read_only: false }),
                entry(4, wgpu::BufferBindingType::Storage { read_only: false }),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("sweep.integrate.pipeline_layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        Pipelines {
            layout,
            pipeline_layout,
            cache: HashMap::new(),
        }
    }

    /// Whether the pipeline of a variant is built already.
    pub fn has(&self, v: &Variant) -> bool {
        self.cache.contains_key(v)
    }

    /// The pipeline of a variant, built on first use.
    pub fn get(&mut self, device: &wgpu::Device, v: &Variant) -> Result<&wgpu::ComputePipeline> {
        if !self.cache.contains_key(v) {
            let label = v.label();
            let shader = integrator();
            let joined = v.joined();
            let src = joined.text.clone();
            let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
            let desc = wgpu::ShaderModuleDescriptor {
                label: Some(&label),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            };
            let checks = wgpu::ShaderRuntimeChecks {
                force_loop_bounding: false,
                ..wgpu::ShaderRuntimeChecks::checked()
            };
            // SAFETY: naga's forced loop bound is only needed for shaders that may loop
            // forever; every loop of the integrator is bounded (the main loop by the step
            // budget and its work counter, the others by constants). Without the bound, Mesa
            // can unroll the constant loops, which llvmpipe would otherwise count against
            // its limit of 65,535 loop iterations per invocation. Bounds checks stay on.
            let module = unsafe { device.create_shader_module_trusted(desc, checks) };
            let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(&label),
                layout: Some(&self.pipeline_layout),
                module: &module,
                entry_point: Some(shader.entry),
                compilation_options: Default::default(),
                cache: None,
            });
            if let Some(e) = pollster::block_on(scope.pop()) {
                // naga's own message, its position mapped to a file of shaders/ (wgpu's gives
                // lines of the joined source); wgpu's, mapped, where naga alone finds nothing.
                let why = match joined.module(&label) {
                    Err(m) => m,
                    Ok(_) => joined.annotate(&joined.annotate(&e.to_string(), &label), "wgsl"),
                };
                return Err(Error::Run(format!(
                    "shader {} ({label}): {why}",
                    shader.name
                )));
            }
            self.cache.insert(*v, pipeline);
        }
        Ok(&self.cache[v])
    }
}
