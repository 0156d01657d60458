//! Adapter selection (discrete > integrated > virtual > software) and the
//! device, queue and compiled pipelines the executors share.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use crate::error::{EngineError, Result};
use crate::shaders::Kernel;

/// A kernel with its pipeline-overridable constants.
type PipelineKey = (Kernel, Vec<(&'static str, u32)>);

/// Slack after every storage buffer: a conv tile reads at most
/// 8 columns x stride past the last output column of a row.
pub const READ_SLACK_BYTES: u64 = 4 * 256;

pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pipelines: Mutex<HashMap<PipelineKey, Arc<wgpu::ComputePipeline>>>,
}

fn rank(info: &wgpu::AdapterInfo) -> u32 {
    let kind = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 40,
        wgpu::DeviceType::IntegratedGpu => 30,
        wgpu::DeviceType::VirtualGpu => 20,
        wgpu::DeviceType::Cpu => 10,
        wgpu::DeviceType::Other => 0,
    };
    // Prefer the native compute APIs over GL for the same kind of device.
    let api = match info.backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 2,
        _ => 0,
    };
    kind + api
}

/// Whether an adapter is a software rasteriser on the CPU (llvmpipe /
/// lavapipe, SwiftShader, WARP): correct, but slower than the native CPU
/// backend, so it is used only when a GPU is asked for.
pub fn is_software(info: &wgpu::AdapterInfo) -> bool {
    let name = info.name.to_ascii_lowercase();
    info.device_type == wgpu::DeviceType::Cpu || ["llvmpipe", "lavapipe", "swiftshader", "softpipe", "warp"].iter().any(|s| name.contains(s))
}

impl GpuContext {
    /// Opens the best compute-capable adapter, software ones included, or
    /// says what was searched.
    pub fn new() -> Result<Arc<Self>> {
        Self::open(true)
    }

    /// Opens the best compute-capable hardware adapter; software adapters
    /// are listed as seen but never opened.
    pub fn new_hardware() -> Result<Arc<Self>> {
        Self::open(false)
    }

    fn open(allow_software: bool) -> Result<Arc<Self>> {
        // Native compute APIs first; GL (noisy to probe, weaker compute)
        // only when none of them has an adapter. WGPU_BACKEND overrides.
        let tiers = match wgpu::Backends::from_env() {
            Some(b) => vec![b],
            None => vec![wgpu::Backends::PRIMARY, wgpu::Backends::GL],
        };
        let mut seen = Vec::new();
        for backends in tiers {
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
            desc.backends = backends;
            let instance = wgpu::Instance::new(desc);
            let adapters = pollster::block_on(instance.enumerate_adapters(backends));
            if let Some(ctx) = Self::open_best(adapters, allow_software, &mut seen)? {
                return Ok(ctx);
            }
        }
        let what = if allow_software { "compute-capable" } else { "a compute-capable hardware GPU" };
        let found = if seen.is_empty() { "no adapters at all".to_string() } else { format!("none {what} among {}", seen.join(", ")) };
        Err(EngineError::NoAdapter(found))
    }

    fn open_best(adapters: Vec<wgpu::Adapter>, allow_software: bool, seen: &mut Vec<String>) -> Result<Option<Arc<Self>>> {
        let mut best: Option<(u32, wgpu::Adapter)> = None;
        for adapter in adapters {
            let info = adapter.get_info();
            let caps = adapter.get_downlevel_capabilities();
            let limits = adapter.limits();
            seen.push(format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type));
            let usable = caps.flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS) && limits.max_storage_buffers_per_shader_stage >= 4;
            if !usable || (!allow_software && is_software(&info)) {
                continue;
            }
            let r = rank(&info);
            if best.as_ref().is_none_or(|(br, _)| r > *br) {
                best = Some((r, adapter));
            }
        }
        let Some((_, adapter)) = best else {
            return Ok(None);
        };
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("sheepdog-engine"),
            required_features: wgpu::Features::empty(),
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| EngineError::DeviceRequest { adapter: info.name.clone(), reason: e.to_string() })?;
        tracing::info!(adapter = %info.name, backend = ?info.backend, "GPU adapter selected");
        Ok(Some(Arc::new(Self { device, queue, info, pipelines: Mutex::new(HashMap::new()) })))
    }

    /// A name people recognise, saying when the adapter is a software one:
    /// `llvmpipe (LLVM 15.0.6, 256 bits) [Vulkan, Cpu, software]`.
    pub fn adapter_name(&self) -> String {
        let software = if self.is_software() { ", software" } else { "" };
        format!("{} [{:?}, {:?}{software}]", self.info.name, self.info.backend, self.info.device_type)
    }

    /// Whether this is a software adapter (see [`is_software`]).
    pub fn is_software(&self) -> bool {
        is_software(&self.info)
    }

    /// The compiled pipeline of `kernel`, created once per context.
    pub fn pipeline(&self, kernel: Kernel) -> Result<Arc<wgpu::ComputePipeline>> {
        self.pipeline_specialized(kernel, &[])
    }

    /// `kernel` with its `override` constants set (e.g. the kernel size of a
    /// convolution, so the compiler unrolls the tap loops); one pipeline per
    /// distinct set of values.
    pub fn pipeline_specialized(&self, kernel: Kernel, constants: &[(&'static str, u32)]) -> Result<Arc<wgpu::ComputePipeline>> {
        let key = (kernel, constants.to_vec());
        let mut cache = self.pipelines.lock().map_err(|_| EngineError::Gpu("pipeline cache poisoned".into()))?;
        if let Some(p) = cache.get(&key) {
            return Ok(p.clone());
        }
        let values: Vec<(&str, f64)> = constants.iter().map(|(k, v)| (*k, *v as f64)).collect();
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(kernel.name),
            source: wgpu::ShaderSource::Wgsl(kernel.source().into()),
        });
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(kernel.name),
            layout: None,
            module: &module,
            entry_point: Some(kernel.entry),
            compilation_options: wgpu::PipelineCompilationOptions { constants: &values, ..Default::default() },
            cache: None,
        });
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(EngineError::Gpu(format!("kernel {} ({}): {err}", kernel.name, kernel.file)));
        }
        let pipeline = Arc::new(pipeline);
        cache.insert(key, pipeline.clone());
        Ok(pipeline)
    }

    /// A storage buffer of at least `bytes`, plus [`READ_SLACK_BYTES`] so the
    /// convolution kernels may read (never write) a few columns past a
    /// tensor's end instead of clamping every index.
    pub fn storage_buffer(&self, label: &str, bytes: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: (bytes + READ_SLACK_BYTES).next_multiple_of(16),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        })
    }

    pub fn storage_buffer_init(&self, label: &str, data: &[u8]) -> wgpu::Buffer {
        let buf = self.storage_buffer(label, data.len() as u64);
        self.queue.write_buffer(&buf, 0, data);
        buf
    }

    pub fn uniform_buffer(&self, label: &str, words: &[u32]) -> wgpu::Buffer {
        let mut padded = words.to_vec();
        padded.resize(words.len().next_multiple_of(4).max(4), 0);
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: (padded.len() * 4) as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue.write_buffer(&buf, 0, bytemuck::cast_slice(&padded));
        buf
    }

    pub fn bind_group(&self, pipeline: &wgpu::ComputePipeline, label: &str, buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
        let layout = pipeline.get_bind_group_layout(0);
        let entries: Vec<_> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout: &layout, entries: &entries })
    }

    /// A bind group of only the `bindings` (indices into `buffers`) that the
    /// entry point uses (auto layouts drop the others).
    pub fn bind_group_partial(&self, pipeline: &wgpu::ComputePipeline, label: &str, buffers: &[&wgpu::Buffer], bindings: &[u32]) -> wgpu::BindGroup {
        let layout = pipeline.get_bind_group_layout(0);
        let entries: Vec<_> =
            bindings.iter().map(|&i| wgpu::BindGroupEntry { binding: i, resource: buffers[i as usize].as_entire_binding() }).collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout: &layout, entries: &entries })
    }

    /// Copies `bytes` of each buffer back to the host after `encoder`'s work.
    pub fn submit_and_read(&self, mut encoder: wgpu::CommandEncoder, reads: &[(&wgpu::Buffer, u64)]) -> Result<Vec<Vec<u8>>> {
        let staging: Vec<wgpu::Buffer> = reads
            .iter()
            .map(|(src, bytes)| {
                let dst = self.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("readback"),
                    size: (*bytes).max(4).next_multiple_of(4),
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                encoder.copy_buffer_to_buffer(src, 0, &dst, 0, (*bytes).max(4).next_multiple_of(4));
                dst
            })
            .collect();
        self.queue.submit([encoder.finish()]);
        for buf in &staging {
            buf.map_async(wgpu::MapMode::Read, .., |_| {});
        }
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| EngineError::Gpu(format!("poll: {e}")))?;
        let mut out = Vec::with_capacity(staging.len());
        for (buf, (_, bytes)) in staging.iter().zip(reads) {
            let view = buf.get_mapped_range(..).map_err(|e| EngineError::Gpu(format!("map: {e}")))?;
            out.push(view[..*bytes as usize].to_vec());
            drop(view);
            buf.unmap();
        }
        Ok(out)
    }
}

/// Workgroups for `threads` invocations of a 64-wide flat kernel, split over
/// x and y so no dimension exceeds the 65535 limit (kernels rebuild the flat
/// index from `num_workgroups`).
pub fn flat_workgroups(threads: usize) -> (u32, u32) {
    let groups = threads.div_ceil(64).max(1);
    let x = groups.min(65535);
    (x as u32, groups.div_ceil(x) as u32)
}
