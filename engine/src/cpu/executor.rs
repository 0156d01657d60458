//! Runs a [`Graph`] on the CPU with the planner's buffers.

use std::time::Instant;

use crate::cpu::ops;
use crate::error::{EngineError, Result};
use crate::graph::{Graph, Op};
use crate::kernel::{node_flops, ProfileEntry};
use crate::planner::BufferPlan;

pub struct CpuGraph {
    graph: Graph,
    plan: BufferPlan,
    buffers: Vec<Vec<f32>>,
    /// The kernel (and packed weights) of every convolution node, prepared
    /// once at compile time.
    convs: Vec<Option<ops::ConvPlan>>,
    /// Wall time of every node in the last run (for profiles).
    last_timings: Vec<(usize, std::time::Duration)>,
}

impl CpuGraph {
    /// Compiles `graph` after the rewrite pass.
    pub fn new(graph: Graph) -> Result<Self> {
        Ok(Self::new_unoptimized(crate::rewrite::optimize(&graph)?))
    }

    /// Compiles `graph` exactly as it is (the reference the rewrite pass is
    /// tested against: batch norms and unfused ops run as recorded).
    pub fn new_unoptimized(graph: Graph) -> Self {
        let plan = BufferPlan::new(&graph);
        let buffers = plan.slot_len.iter().map(|&n| vec![0.0; n]).collect();
        let convs = graph
            .nodes
            .iter()
            .map(|n| match &n.op {
                Op::Conv2d(c) => Some(ops::ConvPlan::new(c, graph.shape(n.inputs[0]))),
                _ => None,
            })
            .collect();
        Self { graph, plan, buffers, convs, last_timings: Vec::new() }
    }

    pub fn graph(&self) -> &Graph {
        &self.graph
    }

    /// The kernel of node `i` as profiles print it.
    pub fn kernel_name(&self, i: usize) -> &'static str {
        self.convs.get(i).and_then(Option::as_ref).map_or_else(|| self.graph.nodes[i].op.name(), |p| p.kernel.name())
    }

    /// Wall time, kernel and FLOPs of every node of one run.
    pub fn profile(&mut self, inputs: &[&[u8]]) -> Result<Vec<ProfileEntry>> {
        self.run(inputs)?;
        Ok(self
            .last_timings
            .iter()
            .map(|&(i, time)| {
                let node = &self.graph.nodes[i];
                ProfileEntry { label: node.label.clone(), op: node.op.name(), kernel: self.kernel_name(i), flops: node_flops(&self.graph, node), time }
            })
            .collect())
    }

    /// Runs the graph; `inputs[i]` holds the bytes of graph input `i`
    /// (f32 little-endian, or packed RGBA8 for a letterbox input).
    pub fn run(&mut self, inputs: &[&[u8]]) -> Result<Vec<Vec<f32>>> {
        check_inputs(&self.graph, inputs)?;
        for (v, bytes) in self.graph.inputs.iter().zip(inputs) {
            let buf = &mut self.buffers[self.plan.slot_of[v.0]];
            bytemuck::cast_slice_mut::<f32, u8>(buf)[..bytes.len()].copy_from_slice(bytes);
        }
        // Node indices, not labels: no allocation per node on the hot path.
        let mut timings = std::mem::take(&mut self.last_timings);
        timings.clear();
        for (ni, node) in self.graph.nodes.iter().enumerate() {
            let start = Instant::now();
            if matches!(node.op, Op::Reshape { .. }) {
                continue; // shares its input's buffer
            }
            let out_slot = self.plan.slot_of[node.output.0];
            let mut out = std::mem::take(&mut self.buffers[out_slot]);
            let os = self.graph.shape(node.output);
            let o = &mut out[..os.numel()];
            let arg = |i: usize| {
                let v = node.inputs[i];
                let s = self.graph.shape(v);
                (&self.buffers[self.plan.slot_of[v.0]][..s.numel()], s)
            };
            match &node.op {
                Op::Input => {}
                Op::Pad { top, left, bottom, right, value } => {
                    let (x, s) = arg(0);
                    ops::pad(x, s, (*top, *left, *bottom, *right), *value, o);
                }
                Op::Conv2d(c) => {
                    let (x, s) = arg(0);
                    let residual = (node.inputs.len() == 2).then(|| arg(1).0);
                    match self.convs.get(ni).and_then(Option::as_ref) {
                        Some(plan) => ops::conv2d_with(plan, x, s, c, residual, os, o),
                        None => ops::conv2d_with(&ops::ConvPlan::new(c, s), x, s, c, residual, os, o),
                    }
                }
                Op::BatchNorm(bn) => {
                    let (x, s) = arg(0);
                    ops::batch_norm(x, s, bn, o);
                }
                Op::MaxPool { kernel, stride, padding } => {
                    let (x, s) = arg(0);
                    ops::maxpool(x, s, *kernel, *stride, *padding, os, o);
                }
                Op::Upsample { scale_h, scale_w } => {
                    let (x, s) = arg(0);
                    ops::upsample(x, s, *scale_h, *scale_w, os, o);
                }
                Op::Concat => {
                    let mut c0 = 0;
                    for i in 0..node.inputs.len() {
                        let (x, s) = arg(i);
                        ops::copy_channels(x, s, 0, os, c0, s.c, o);
                        c0 += s.c;
                    }
                }
                Op::SliceChannels { start, len } => {
                    let (x, s) = arg(0);
                    ops::copy_channels(x, s, *start, os, 0, *len, o);
                }
                Op::ChannelShuffle { groups } => {
                    let (x, s) = arg(0);
                    ops::channel_shuffle(x, s, *groups, o);
                }
                Op::Binary(op) => {
                    let ((a, sa), (b, sb)) = (arg(0), arg(1));
                    ops::binary(*op, a, sa, b, sb, os, o);
                }
                Op::ScaleAdd => {
                    let ((x, s), (g, _), (y, _)) = (arg(0), arg(1), arg(2));
                    ops::scale_add(x, g, y, s, o);
                }
                Op::AvgPool { kernel, stride, padding, count_include_pad } => {
                    let (x, s) = arg(0);
                    ops::avgpool(x, s, *kernel, *stride, *padding, *count_include_pad, os, o);
                }
                Op::GlobalAvgPool => {
                    let (x, s) = arg(0);
                    ops::global_avgpool(x, s, o);
                }
                Op::Reshape { .. } => unreachable!("reshapes are aliases, skipped above"),
                Op::Permute { dims, perm, .. } => ops::permute(arg(0).0, dims, perm, o),
                Op::Activation(a) => ops::activation(arg(0).0, *a, o),
                Op::SoftmaxChannels => {
                    let (x, s) = arg(0);
                    ops::softmax_channels(x, s, o);
                }
                Op::Letterbox { images, size, pad_value, stretch } => {
                    let (x, _) = arg(0);
                    ops::letterbox(bytemuck::cast_slice(x), images, *size, *pad_value, *stretch, o);
                }
                Op::CropResize { images, out_h, out_w, mean, std, .. } => {
                    let (x, _) = arg(0);
                    let (b, _) = arg(1);
                    ops::crop_resize(bytemuck::cast_slice(x), images, b, *out_h, *out_w, *mean, *std, o);
                }
                Op::Yolov8Decode { strides, reg_max, num_classes, dfl } => {
                    let levels: Vec<_> = (0..node.inputs.len()).map(arg).collect();
                    ops::yolov8_decode(&levels, strides, *reg_max, *num_classes, dfl, os, o);
                }
            }
            self.buffers[out_slot] = out;
            timings.push((ni, start.elapsed()));
        }
        if tracing::enabled!(tracing::Level::TRACE) {
            for &(i, t) in &timings {
                tracing::trace!(node = self.graph.nodes[i].label.as_str(), ms = t.as_secs_f64() * 1e3, "cpu node time");
            }
        }
        self.last_timings = timings;
        Ok(self
            .graph
            .outputs
            .iter()
            .map(|v| self.buffers[self.plan.slot_of[v.0]][..self.graph.shape(*v).numel()].to_vec())
            .collect())
    }
}

pub(crate) fn check_inputs(graph: &Graph, inputs: &[&[u8]]) -> Result<()> {
    if inputs.len() != graph.inputs.len() {
        return Err(EngineError::Input(format!("graph takes {} input(s), got {}", graph.inputs.len(), inputs.len())));
    }
    for (i, (v, bytes)) in graph.inputs.iter().zip(inputs).enumerate() {
        let want = graph.shape(*v).numel() * 4;
        if bytes.len() != want {
            return Err(EngineError::Input(format!(
                "input {i} has {} bytes, its shape {} needs {want}",
                bytes.len(),
                graph.shape(*v)
            )));
        }
    }
    Ok(())
}
