//! Backend choice: a GPU adapter through wgpu, or the CPU reference.
//! `--backend` wins over `SHEEPDOG_BACKEND`; the default is `auto`, which
//! takes a hardware GPU when there is one and else the native CPU backend:
//! a software Vulkan adapter (lavapipe) computes the same results many times
//! slower than the CPU backend on the same cores, so it runs only when a GPU
//! is asked for by name.

use std::str::FromStr;
use std::sync::Arc;

use crate::cpu::CpuGraph;
use crate::error::{EngineError, Result};
use crate::gpu::{GpuContext, GpuGraph};
use crate::graph::Graph;
use crate::kernel::ProfileEntry;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BackendKind {
    /// The best hardware GPU adapter, else the CPU backend.
    #[default]
    Auto,
    /// A GPU adapter (a software one included) or an error.
    Gpu,
    Cpu,
}

impl FromStr for BackendKind {
    type Err = EngineError;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Ok(Self::Auto),
            "gpu" => Ok(Self::Gpu),
            "cpu" => Ok(Self::Cpu),
            other => Err(EngineError::UnknownBackend(other.to_string())),
        }
    }
}

impl BackendKind {
    /// The explicit choice if any, else `SHEEPDOG_BACKEND`, else auto.
    pub fn resolve(explicit: Option<&str>) -> Result<Self> {
        match explicit {
            Some(s) => s.parse(),
            None => match std::env::var("SHEEPDOG_BACKEND") {
                Ok(s) if !s.is_empty() => s.parse(),
                _ => Ok(Self::Auto),
            },
        }
    }
}

#[derive(Clone)]
pub enum Device {
    Gpu(Arc<GpuContext>),
    Cpu,
}

impl Device {
    pub fn new(kind: BackendKind) -> Result<Self> {
        match kind {
            BackendKind::Cpu => Ok(Device::Cpu),
            BackendKind::Gpu => Ok(Device::Gpu(GpuContext::new()?)),
            BackendKind::Auto => match GpuContext::new_hardware() {
                Ok(ctx) => Ok(Device::Gpu(ctx)),
                Err(err) => {
                    tracing::info!("{err}; using the CPU backend");
                    Ok(Device::Cpu)
                }
            },
        }
    }

    /// `gpu` or `cpu`.
    pub fn backend_name(&self) -> &'static str {
        match self {
            Device::Gpu(_) => "gpu",
            Device::Cpu => "cpu",
        }
    }

    /// The adapter in use, as every computing command prints it.
    pub fn adapter_name(&self) -> String {
        match self {
            Device::Gpu(ctx) => ctx.adapter_name(),
            Device::Cpu => format!("cpu ({} threads)", rayon::current_num_threads()),
        }
    }

    /// Compiles `graph` with its input `input` stored in graph `other`'s
    /// input `other_input` (on a GPU: the same device buffer, so data
    /// uploaded for one is read by both; on the CPU an ordinary compile).
    pub fn compile_sharing(&self, graph: &Graph, input: usize, other: &CompiledGraph, other_input: usize) -> Result<CompiledGraph> {
        match (self, other) {
            (Device::Gpu(ctx), CompiledGraph::Gpu(o)) => {
                let buffer = o.input_buffer(other_input).ok_or_else(|| EngineError::Input(format!("no input {other_input} to share")))?;
                Ok(CompiledGraph::Gpu(Box::new(GpuGraph::new_sharing(ctx.clone(), graph, &[(input, buffer)])?)))
            }
            _ => self.compile(graph),
        }
    }

    pub fn compile(&self, graph: &Graph) -> Result<CompiledGraph> {
        Ok(match self {
            Device::Gpu(ctx) => CompiledGraph::Gpu(Box::new(GpuGraph::new(ctx.clone(), graph)?)),
            Device::Cpu => CompiledGraph::Cpu(Box::new(CpuGraph::new(graph.clone())?)),
        })
    }
}

/// A graph ready to run on one backend.
pub enum CompiledGraph {
    Gpu(Box<GpuGraph>),
    Cpu(Box<CpuGraph>),
}

impl CompiledGraph {
    /// Runs once: `inputs[i]` are the bytes of graph input `i`; returns every output.
    pub fn run(&mut self, inputs: &[&[u8]]) -> Result<Vec<Vec<f32>>> {
        match self {
            CompiledGraph::Gpu(g) => g.run(inputs),
            CompiledGraph::Cpu(g) => g.run(inputs),
        }
    }

    /// Runs with inputs that may already be resident: on a GPU a `None`
    /// input is used as it is in its (possibly shared) device buffer; the
    /// CPU backend takes `fallback` bytes for it.
    pub fn run_resident(&mut self, inputs: &[Option<&[u8]>], fallback: &[&[u8]]) -> Result<Vec<Vec<f32>>> {
        match self {
            CompiledGraph::Gpu(g) => g.run_resident(inputs),
            CompiledGraph::Cpu(g) => {
                let bytes: Vec<&[u8]> = inputs.iter().zip(fallback).map(|(i, f)| i.unwrap_or(f)).collect();
                g.run(&bytes)
            }
        }
    }

    /// Wall time, kernel and FLOPs of every node: on a GPU each dispatch is
    /// submitted and waited for on its own, so the total exceeds `run`'s.
    pub fn profile(&mut self, inputs: &[&[u8]]) -> Result<Vec<ProfileEntry>> {
        match self {
            CompiledGraph::Gpu(g) => g.profile(inputs),
            CompiledGraph::Cpu(g) => g.profile(inputs),
        }
    }

    pub fn is_gpu(&self) -> bool {
        matches!(self, CompiledGraph::Gpu(_))
    }
}
