//! Compiles a [`Graph`] for the GPU once (lowering, buffer plan, weights
//! upload, one bind group per dispatch) and runs it as one compute pass in
//! one submission per call.

use std::sync::Arc;

use crate::cpu::executor::check_inputs;
use crate::error::{EngineError, Result};
use crate::gpu::context::{flat_workgroups, GpuContext};
use crate::graph::{Activation, BinaryOp, Conv2d, Graph, LetterboxPlacement, Node, Op, Shape, ValueId};
use crate::kernel::{choose_gpu, node_flops, ConvKernel, ProfileEntry};
use crate::planner::BufferPlan;
use crate::gpu::uniforms::{
    ActivationParams, BinaryParams, ChannelsParams, ConvParams, CropParams, DecodeParams, DepthwiseParams, FcParams, GlobalPoolParams, LetterboxParams,
    PadParams, PermuteParams, PointwiseParams, PoolParams, ScaleAddParams, SoftmaxParams, Uniform, UpsampleParams,
};
use crate::shaders::{self, Kernel};

struct Dispatch {
    /// The graph node this dispatch belongs to (for profiles).
    node: usize,
    /// The kernel it runs, as profiles print it.
    kernel: &'static str,
    pipeline: Arc<wgpu::ComputePipeline>,
    bind_group: wgpu::BindGroup,
    workgroups: (u32, u32, u32),
}

pub struct GpuGraph {
    ctx: Arc<GpuContext>,
    graph: Graph,
    plan: BufferPlan,
    buffers: Vec<wgpu::Buffer>,
    dispatches: Vec<Dispatch>,
    /// Weights, biases and uniforms, kept alive for the bind groups.
    _constants: Vec<wgpu::Buffer>,
    /// Index of the node being recorded.
    recording: usize,
    /// The kernel chosen for the node being recorded.
    recording_kernel: &'static str,
}

fn is_depthwise(c: &Conv2d, input: Shape) -> bool {
    choose_gpu(c, input) == ConvKernel::Depthwise
}

fn is_pointwise(c: &Conv2d, input: Shape) -> bool {
    choose_gpu(c, input) == ConvKernel::PointwiseGemm
}

/// GPU lowering: the general convolutions read pre-padded inputs, so a
/// padded conv becomes pad + conv (depthwise ones pad in their kernel).
/// Everything else maps one to one.
pub fn lower(graph: &Graph) -> Result<Graph> {
    let graph = &crate::rewrite::optimize(graph)?;
    let mut out = Graph::new();
    let mut map = vec![None; graph.shapes.len()];
    let get = |map: &Vec<Option<ValueId>>, v: ValueId| map[v.0].expect("topological order");
    for node in &graph.nodes {
        let new_value = match &node.op {
            Op::Input => out.input(graph.shape(node.output)),
            // A residual only the pointwise kernel fuses: elsewhere conv, add, activation.
            Op::Conv2d(c) if node.inputs.len() == 2 && !is_pointwise(c, graph.shape(node.inputs[0])) => {
                let x = get(&map, node.inputs[0]);
                let r = get(&map, node.inputs[1]);
                let linear = Conv2d { activation: Activation::None, ..c.clone() };
                let y = lower_conv(&mut out, &linear, x, graph.shape(node.inputs[0]), &node.label)?;
                let sum = out.push(Op::Binary(BinaryOp::Add), &[y, r], format!("{}.residual", node.label))?;
                match c.activation {
                    Activation::None => sum,
                    act => out.push(Op::Activation(act), &[sum], format!("{}.act", node.label))?,
                }
            }
            Op::Conv2d(c) if node.inputs.len() == 1 => {
                lower_conv(&mut out, c, get(&map, node.inputs[0]), graph.shape(node.inputs[0]), &node.label)?
            }
            op => {
                let inputs: Vec<_> = node.inputs.iter().map(|&v| get(&map, v)).collect();
                out.push(op.clone(), &inputs, node.label.clone())?
            }
        };
        map[node.output.0] = Some(new_value);
    }
    for v in &graph.outputs {
        out.mark_output(get(&map, *v));
    }
    Ok(out)
}

/// A single-input conv: padded convs (except depthwise ones) become pad + conv.
fn lower_conv(out: &mut Graph, c: &Conv2d, x: ValueId, s: Shape, label: &str) -> Result<ValueId> {
    if c.padding == (0, 0, 0, 0) || is_depthwise(c, s) {
        return out.push(Op::Conv2d(c.clone()), &[x], label.to_string());
    }
    let (top, left, bottom, right) = c.padding;
    let padded = out.push(Op::Pad { top, left, bottom, right, value: 0.0 }, &[x], format!("{label}.pad"))?;
    let conv = Conv2d { padding: (0, 0, 0, 0), ..c.clone() };
    out.push(Op::Conv2d(conv), &[padded], label.to_string())
}

impl GpuGraph {
    pub fn new(ctx: Arc<GpuContext>, graph: &Graph) -> Result<Self> {
        Self::new_sharing(ctx, graph, &[])
    }

    /// Like `new`, but graph input `i` lives in the given buffer (another
    /// graph's input, already on the device): pixels uploaded once feed
    /// both the detector and the re-id crops.
    pub fn new_sharing(ctx: Arc<GpuContext>, graph: &Graph, shared: &[(usize, wgpu::Buffer)]) -> Result<Self> {
        let graph = lower(graph)?;
        let plan = BufferPlan::new(&graph);
        let mut buffers: Vec<wgpu::Buffer> =
            plan.slot_len.iter().enumerate().map(|(i, &n)| ctx.storage_buffer(&format!("slot{i}"), (n * 4) as u64)).collect();
        for (input, buffer) in shared {
            let v = graph.inputs.get(*input).ok_or_else(|| EngineError::Input(format!("no graph input {input} to share")))?;
            let need = (graph.shape(*v).numel() * 4) as u64;
            if buffer.size() < need {
                return Err(EngineError::Input(format!("shared buffer of {} bytes for input {input} of {need}", buffer.size())));
            }
            buffers[plan.slot_of[v.0]] = buffer.clone();
        }
        let mut this = Self { ctx, graph, plan, buffers, dispatches: Vec::new(), _constants: Vec::new(), recording: 0, recording_kernel: "" };
        let nodes = this.graph.nodes.clone();
        for (i, node) in nodes.iter().enumerate() {
            this.recording = i;
            this.recording_kernel = match &node.op {
                Op::Conv2d(c) => choose_gpu(c, this.graph.shape(node.inputs[0])).name(),
                op => op.name(),
            };
            this.record(node).map_err(|e| match e {
                EngineError::Gpu(reason) => EngineError::Graph { node: node.label.clone(), op: node.op.name(), reason },
                other => other,
            })?;
        }
        Ok(this)
    }

    pub fn graph(&self) -> &Graph {
        &self.graph
    }

    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    fn buf(&self, v: crate::graph::ValueId) -> &wgpu::Buffer {
        &self.buffers[self.plan.slot_of[v.0]]
    }

    fn push(&mut self, kernel: Kernel, label: &str, bindings: Vec<wgpu::Buffer>, params: &[u32], workgroups: (u32, u32, u32)) -> Result<()> {
        self.push_specialized(kernel, &[], label, bindings, params, workgroups)
    }

    fn push_specialized(
        &mut self,
        kernel: Kernel,
        constants: &[(&'static str, u32)],
        label: &str,
        bindings: Vec<wgpu::Buffer>,
        params: &[u32],
        workgroups: (u32, u32, u32),
    ) -> Result<()> {
        let pipeline = self.ctx.pipeline_specialized(kernel, constants)?;
        let uniform = self.ctx.uniform_buffer(label, params);
        let mut all: Vec<&wgpu::Buffer> = bindings.iter().collect();
        all.push(&uniform);
        let bind_group = self.ctx.bind_group(&pipeline, label, &all);
        self._constants.push(uniform);
        let node = self.graph.nodes.len().min(self.recording);
        self.dispatches.push(Dispatch { node, kernel: self.recording_kernel, pipeline, bind_group, workgroups });
        Ok(())
    }

    fn flat(&mut self, kernel: Kernel, label: &str, bindings: Vec<wgpu::Buffer>, params: &[u32], threads: usize) -> Result<()> {
        let (x, y) = flat_workgroups(threads);
        self.push(kernel, label, bindings, params, (x, y, 1))
    }

    /// A channel move over `planes` planes of `params.hw` pixels, 4 pixels
    /// of one plane per invocation; sets `params.quads`, the invocations
    /// per plane.
    fn planes(&mut self, kernel: Kernel, label: &str, bindings: Vec<wgpu::Buffer>, mut params: ChannelsParams, planes: usize) -> Result<()> {
        let quads = (params.hw as usize).div_ceil(4).max(1);
        params.quads = quads as u32;
        self.flat(kernel, label, bindings, params.words(), planes * quads)
    }

    fn record(&mut self, node: &Node) -> Result<()> {
        let os = self.graph.shape(node.output);
        let out = self.buf(node.output).clone();
        let ins: Vec<(wgpu::Buffer, Shape)> =
            node.inputs.iter().map(|&v| (self.buf(v).clone(), self.graph.shape(v))).collect();
        let input = |i: usize| ins[i].clone();
        let u = |x: usize| x as u32;
        let label = node.label.as_str();
        match &node.op {
            Op::Input => Ok(()),
            Op::Pad { top, left, value, .. } => {
                let (x, s) = input(0);
                let params = PadParams { h: u(s.h), w: u(s.w), oh: u(os.h), ow: u(os.w), top: u(*top), left: u(*left), total: u(os.numel()), value: value.to_bits() };
                self.flat(shaders::PAD, label, vec![x, out], params.words(), os.numel())
            }
            Op::Conv2d(c) if node.inputs.len() == 2 => {
                // lower() left only pointwise convs with a residual
                let (x, s) = input(0);
                let (r, _) = input(1);
                self.record_pointwise(label, c, x, s, Some(r), out)
            }
            Op::Conv2d(c) => {
                let (x, s) = input(0);
                self.record_conv(label, c, x, s, out, os)
            }
            Op::BatchNorm(_) => Err(EngineError::Gpu("batch norm left by the rewrite pass (it folds or converts every one)".into())),
            Op::MaxPool { kernel, stride, padding } => {
                let (x, s) = input(0);
                let params = PoolParams {
                    h: u(s.h), w: u(s.w), oh: u(os.h), ow: u(os.w), kh: u(kernel.0), kw: u(kernel.1), sh: u(stride.0), sw: u(stride.1),
                    ph: u(padding.0), pw: u(padding.1), total: u(os.numel()), rows: u(os.n * os.c * os.h), quads: u(os.w.div_ceil(4)),
                    ..Default::default()
                };
                // 4 outputs of a row per invocation (see pool.wgsl)
                self.flat(shaders::MAXPOOL, label, vec![x, out], params.words(), os.n * os.c * os.h * os.w.div_ceil(4))
            }
            Op::Upsample { scale_h, scale_w } => {
                let (x, s) = input(0);
                let params = UpsampleParams { h: u(s.h), w: u(s.w), sh: u(*scale_h), sw: u(*scale_w), total: u(os.numel()), ..Default::default() };
                self.flat(shaders::UPSAMPLE, label, vec![x, out], params.words(), os.numel())
            }
            Op::Concat => {
                let mut c0 = 0;
                for i in 0..node.inputs.len() {
                    let (x, s) = input(i);
                    let params = ChannelsParams { n: u(s.n), hw: u(s.hw()), src_c: u(s.c), dst_c: u(os.c), dst_c0: u(c0), count: u(s.c), ..Default::default() };
                    self.planes(shaders::COPY_CHANNELS, label, vec![x, out.clone()], params, s.n * s.c)?;
                    c0 += s.c;
                }
                Ok(())
            }
            Op::SliceChannels { start, len } => {
                let (x, s) = input(0);
                let params = ChannelsParams { n: u(s.n), hw: u(s.hw()), src_c: u(s.c), src_c0: u(*start), dst_c: u(os.c), count: u(*len), ..Default::default() };
                self.planes(shaders::COPY_CHANNELS, label, vec![x, out], params, s.n * len)
            }
            Op::ChannelShuffle { groups } => {
                let (x, s) = input(0);
                let params = ChannelsParams { n: u(s.n), hw: u(s.hw()), src_c: u(s.c), dst_c: u(s.c), count: u(s.c), groups: u(*groups), ..Default::default() };
                self.planes(shaders::CHANNEL_SHUFFLE, label, vec![x, out], params, s.n * s.c)
            }
            Op::Binary(op) => {
                let (a, sa) = input(0);
                let (b, sb) = input(1);
                let strides = |s: Shape| {
                    let full = [s.c * s.h * s.w, s.h * s.w, s.w, 1];
                    let dims = [s.n, s.c, s.h, s.w];
                    let out_dims = [os.n, os.c, os.h, os.w];
                    std::array::from_fn::<u32, 4, _>(|i| if dims[i] == out_dims[i] { u(full[i]) } else { 0 })
                };
                // How an operand's pixel offset follows from the output pixel
                // (see elementwise.wgsl): the full plane, broadcast, or general.
                let mode = |st: &[u32]| match (st[2], st[3]) {
                    (h, 1) if h == u(os.w) || os.h == 1 => 1,
                    (0, 0) => 2,
                    _ => 0,
                };
                let (sta, stb) = (strides(sa), strides(sb));
                let planes = os.n * os.c;
                let quads = os.hw().div_ceil(4).max(1);
                let params = BinaryParams {
                    planes: u(planes), op: op.code(), c: u(os.c), w: u(os.w), hw: u(os.hw()), a_mode: mode(&sta), b_mode: mode(&stb), quads: u(quads),
                    a_n: sta[0], a_c: sta[1], a_h: sta[2], a_w: sta[3], b_n: stb[0], b_c: stb[1], b_h: stb[2], b_w: stb[3],
                };
                self.flat(shaders::BINARY, label, vec![a, b, out], params.words(), planes * quads)
            }
            Op::ScaleAdd => {
                let ((x, s), (g, _), (y, _)) = (input(0), input(1), input(2));
                let quads = s.hw().div_ceil(4).max(1);
                let planes = s.n * s.c;
                let params = ScaleAddParams { planes: u(planes), hw: u(s.hw()), quads: u(quads), _pad: 0 };
                self.flat(shaders::SCALE_ADD, label, vec![x, g, y, out], params.words(), planes * quads)
            }
            Op::AvgPool { kernel, stride, padding, count_include_pad } => {
                let (x, s) = input(0);
                let params = PoolParams {
                    h: u(s.h), w: u(s.w), oh: u(os.h), ow: u(os.w), kh: u(kernel.0), kw: u(kernel.1), sh: u(stride.0), sw: u(stride.1),
                    ph: u(padding.0), pw: u(padding.1), total: u(os.numel()), count_include_pad: u32::from(*count_include_pad),
                    ..Default::default()
                };
                self.flat(shaders::AVGPOOL, label, vec![x, out], params.words(), os.numel())
            }
            Op::GlobalAvgPool => {
                let (x, s) = input(0);
                let params = GlobalPoolParams { planes: u(s.n * s.c), hw: u(s.hw()), ..Default::default() };
                self.flat(shaders::GLOBAL_AVGPOOL, label, vec![x, out], params.words(), s.n * s.c)
            }
            Op::Reshape { .. } => Ok(()), // an alias of its input's buffer
            Op::Permute { dims, perm, .. } => {
                let (x, _) = input(0);
                let rank = dims.len();
                let mut in_strides = vec![1usize; rank];
                for i in (0..rank.saturating_sub(1)).rev() {
                    in_strides[i] = in_strides[i + 1] * dims[i + 1];
                }
                let mut d = [1u32; 6];
                let mut st = [0u32; 6];
                for (i, &pax) in perm.iter().enumerate() {
                    d[i] = u(dims[pax]);
                    st[i] = u(in_strides[pax]);
                }
                let params = PermuteParams {
                    total: u(os.numel()), rank: u(rank),
                    d0: d[0], d1: d[1], d2: d[2], d3: d[3], d4: d[4], d5: d[5],
                    s0: st[0], s1: st[1], s2: st[2], s3: st[3], s4: st[4], s5: st[5],
                    ..Default::default()
                };
                // 8 elements per invocation (see permute.wgsl)
                self.flat(shaders::PERMUTE, label, vec![x, out], params.words(), os.numel().div_ceil(8))
            }
            Op::Activation(act) => {
                let (x, _) = input(0);
                let (code, alpha) = act.code();
                let params = ActivationParams { total: u(os.numel()), act: code, alpha: alpha.to_bits(), _pad: 0 };
                self.flat(shaders::ACTIVATION_OP, label, vec![x, out], params.words(), os.numel())
            }
            Op::SoftmaxChannels => {
                let (x, s) = input(0);
                let params = SoftmaxParams { n: u(s.n), c: u(s.c), hw: u(s.hw()), _pad: 0 };
                self.flat(shaders::SOFTMAX, label, vec![x, out], params.words(), s.n * s.hw())
            }
            Op::Letterbox { images, size, pad_value, stretch } => {
                let (x, _) = input(0);
                let mut table = Vec::with_capacity(images.len() * 8);
                let mut offset = 0;
                for img in images {
                    let place = LetterboxPlacement::for_mode(*img, *size, *stretch);
                    table.extend([
                        u(offset), u(img.width), u(img.height), u(place.new_width),
                        u(place.new_height), u(place.pad_x), u(place.pad_y), 0,
                    ]);
                    offset += img.width * img.height;
                }
                let table_buf = self.ctx.storage_buffer_init(label, bytemuck::cast_slice(&table));
                self._constants.push(table_buf.clone());
                let params = LetterboxParams { size: u(*size), count: u(images.len()), pad_value: pad_value.to_bits(), _pad: 0 };
                self.flat(shaders::LETTERBOX, label, vec![x, table_buf, out], params.words(), images.len() * size * size)
            }
            Op::CropResize { images, max_boxes, out_h, out_w, mean, std } => {
                let (x, _) = input(0);
                let (b, _) = input(1);
                let mut table = Vec::with_capacity(images.len() * 4);
                let mut offset = 0;
                for img in images {
                    table.extend([u(offset), u(img.width), u(img.height), 0]);
                    offset += img.width * img.height;
                }
                let table_buf = self.ctx.storage_buffer_init(label, bytemuck::cast_slice(&table));
                self._constants.push(table_buf.clone());
                let params = CropParams {
                    out_h: u(*out_h), out_w: u(*out_w), boxes: u(*max_boxes), images: u(images.len()),
                    mean_r: mean[0], mean_g: mean[1], mean_b: mean[2], _p0: 0.0,
                    std_r: std[0], std_g: std[1], std_b: std[2], _p1: 0.0,
                };
                self.flat(shaders::CROP_RESIZE, label, vec![x, b, table_buf, out], params.words(), max_boxes * out_h * out_w)
            }
            Op::Yolov8Decode { strides, reg_max, num_classes, dfl } => {
                let mut bufs = Vec::new();
                let mut dims = [0u32; 9];
                for i in 0..3 {
                    let level = i.min(node.inputs.len() - 1);
                    let (b, s) = input(level);
                    bufs.push(b);
                    if i < node.inputs.len() {
                        dims[i * 3..i * 3 + 3].copy_from_slice(&[u(s.w), u(s.h), u(strides[i])]);
                    }
                }
                bufs.push(out);
                let dfl_buf = self.ctx.storage_buffer_init(&format!("{label}.dfl"), bytemuck::cast_slice(dfl.as_slice()));
                self._constants.push(dfl_buf.clone());
                bufs.push(dfl_buf);
                let params = DecodeParams {
                    n: u(os.n), levels: u(node.inputs.len()), reg_max: u(*reg_max), nc: u(*num_classes),
                    w0: dims[0], h0: dims[1], s0: dims[2], w1: dims[3], h1: dims[4], s1: dims[5], w2: dims[6], h2: dims[7], s2: dims[8],
                    anchors: u(os.w), ..Default::default()
                };
                self.flat(shaders::YOLOV8_DECODE, label, bufs, params.words(), os.n * os.w)
            }
        }
    }

    fn record_depthwise(&mut self, label: &str, c: &Conv2d, x: wgpu::Buffer, s: Shape, out: wgpu::Buffer, os: Shape) -> Result<()> {
        let wbuf = self.ctx.storage_buffer_init(&format!("{label}.weight"), bytemuck::cast_slice(c.weight.as_slice()));
        let bias: Vec<f32> = c.bias.as_ref().map_or_else(|| vec![0.0; s.c], |b| b.to_vec());
        let bbuf = self.ctx.storage_buffer_init(&format!("{label}.bias"), bytemuck::cast_slice(&bias));
        self._constants.push(wbuf.clone());
        self._constants.push(bbuf.clone());
        let (code, alpha) = c.activation.code();
        let u = |x: usize| x as u32;
        let tiles_x = os.w.div_ceil(8);
        let planes = s.n * s.c;
        if planes > 65535 {
            return Err(EngineError::Gpu(format!("{planes} depthwise planes exceed one dispatch")));
        }
        let (pt, pl, _, _) = c.padding;
        // Two output rows per invocation.
        let tiles = os.h.div_ceil(2) * tiles_x;
        let params = DepthwiseParams {
            c: u(s.c), ih: u(s.h), iw: u(s.w), oh: u(os.h), ow: u(os.w), pt: u(pt), pl: u(pl), tiles_x: u(tiles_x),
            act: code, alpha: alpha.to_bits(), planes: u(planes), tiles: u(tiles),
        };
        let constants = [
            ("KH", u(c.kernel.0)), ("KW", u(c.kernel.1)), ("SH", u(c.stride.0)), ("SW", u(c.stride.1)),
            ("DH", u(c.dilation.0)), ("DW", u(c.dilation.1)),
        ];
        let groups_x = u(tiles.div_ceil(64));
        self.push_specialized(shaders::CONV2D_DEPTHWISE, &constants, label, vec![x, wbuf, bbuf, out], params.words(), (groups_x, u(planes), 1))
    }

    /// A 1x1 convolution as a GEMM over pixels (conv2d_pointwise.wgsl),
    /// with `residual` (a tensor of the output's shape) added before the
    /// activation when given.
    #[allow(clippy::too_many_arguments)] // one more than record_conv: the residual
    fn record_pointwise(
        &mut self,
        label: &str,
        c: &Conv2d,
        x: wgpu::Buffer,
        s: Shape,
        residual: Option<wgpu::Buffer>,
        out: wgpu::Buffer,
    ) -> Result<()> {
        let (ic, oc) = (s.c, c.out_channels);
        // Output channels padded to the kernel's block of 8 (2 vec4).
        let ocp = oc.div_ceil(8) * 8;
        let (wbuf, bbuf) = self.upload_1x1(label, c, ic, ocp);
        let (code, alpha) = c.activation.code();
        let u = |x: usize| x as u32;
        let hw4 = s.hw() / 4;
        let blocks = hw4.div_ceil(4);
        let total = s.n * blocks;
        let groups_x = total.div_ceil(64);
        if groups_x > 65535 || ocp / 8 > 65535 {
            return Err(EngineError::Gpu(format!("pointwise conv of {s} to {oc} channels exceeds one dispatch")));
        }
        let params = PointwiseParams { ic: u(ic), oc: u(oc), hw4: u(hw4), ocb: u(ocp / 4), blocks: u(blocks), total: u(total), act: code, alpha: alpha.to_bits() };
        let has_residual = residual.is_some();
        // Without a residual the bias buffer stands in for the binding (read
        // only, never read: RESIDUAL is false).
        let res = residual.unwrap_or_else(|| bbuf.clone());
        self.push_specialized(
            shaders::CONV2D_POINTWISE,
            &[("RESIDUAL", u32::from(has_residual))],
            label,
            vec![x, wbuf, bbuf, res, out],
            params.words(),
            (u(groups_x), u(ocp / 8), 1),
        )
    }

    /// A 1x1 conv's weights transposed to `[in][out]` rows of `padded_oc`
    /// (zeros beyond `out_channels`) and its bias padded alike, on the device
    /// and kept alive with the graph: the layout both 1x1 kernels read.
    fn upload_1x1(&mut self, label: &str, c: &Conv2d, ic: usize, padded_oc: usize) -> (wgpu::Buffer, wgpu::Buffer) {
        let oc = c.out_channels;
        let mut w = vec![0.0f32; ic * padded_oc];
        let mut b = vec![0.0f32; padded_oc];
        for o in 0..oc {
            for i in 0..ic {
                w[i * padded_oc + o] = c.weight[o * ic + i];
            }
            b[o] = c.bias.as_ref().map_or(0.0, |bias| bias[o]);
        }
        let wbuf = self.ctx.storage_buffer_init(&format!("{label}.weight"), bytemuck::cast_slice(&w));
        let bbuf = self.ctx.storage_buffer_init(&format!("{label}.bias"), bytemuck::cast_slice(&b));
        self._constants.push(wbuf.clone());
        self._constants.push(bbuf.clone());
        (wbuf, bbuf)
    }

    /// A fully connected layer (1x1 conv on 1x1 planes) on conv2d_fc.wgsl.
    fn record_fc(&mut self, label: &str, c: &Conv2d, x: wgpu::Buffer, s: Shape, out: wgpu::Buffer) -> Result<()> {
        let (ic, oc) = (s.c, c.out_channels);
        let ocb = oc.div_ceil(4);
        let (wbuf, bbuf) = self.upload_1x1(label, c, ic, ocb * 4);
        let (code, alpha) = c.activation.code();
        let u = |x: usize| x as u32;
        let groups = (s.n * ocb).div_ceil(64);
        if groups > 65535 {
            return Err(EngineError::Gpu(format!("fully connected layer of {s} to {oc} channels exceeds one dispatch")));
        }
        let params = FcParams { n: u(s.n), ic: u(ic), oc: u(oc), ocb: u(ocb), act: code, alpha: alpha.to_bits(), ..Default::default() };
        self.push(shaders::CONV2D_FC, label, vec![x, wbuf, bbuf, out], params.words(), (u(groups), 1, 1))
    }

    fn record_conv(&mut self, label: &str, c: &Conv2d, x: wgpu::Buffer, s: Shape, out: wgpu::Buffer, os: Shape) -> Result<()> {
        let kernel = choose_gpu(c, s);
        match kernel {
            ConvKernel::Depthwise => return self.record_depthwise(label, c, x, s, out, os),
            ConvKernel::PointwiseGemm => return self.record_pointwise(label, c, x, s, None, out),
            ConvKernel::FullyConnected => return self.record_fc(label, c, x, s, out),
            _ => {}
        }
        let g = c.groups;
        let icpg = s.c / g;
        let ocpg = c.out_channels / g;
        // Groups of >= 16 channels take the 16-wide kernel, padded to 16.
        let wide = kernel == ConvKernel::Tile16;
        let ocb = if wide { ocpg.div_ceil(16) * 4 } else { ocpg.div_ceil(4) };
        let (kh, kw) = c.kernel;
        let taps = icpg * kh * kw;
        // Repack [oc][ic][kh][kw] -> [group][tap][oc block of 4], zero-filled
        // past each group's last channel so one vec4 load feeds 4 outputs.
        let mut w = vec![0.0f32; g * taps * ocb * 4];
        let mut b = vec![0.0f32; g * ocb * 4];
        for gi in 0..g {
            for ocl in 0..ocpg {
                let oc = gi * ocpg + ocl;
                for tap in 0..taps {
                    w[(gi * taps + tap) * ocb * 4 + ocl] = c.weight[oc * taps + tap];
                }
                b[gi * ocb * 4 + ocl] = c.bias.as_ref().map_or(0.0, |bias| bias[oc]);
            }
        }
        let wbuf = self.ctx.storage_buffer_init(&format!("{label}.weight"), bytemuck::cast_slice(&w));
        let bbuf = self.ctx.storage_buffer_init(&format!("{label}.bias"), bytemuck::cast_slice(&b));
        self._constants.push(wbuf.clone());
        self._constants.push(bbuf.clone());
        let (code, alpha) = c.activation.code();
        // Column tiles per output row: 8 wide for the wide kernel, else 4.
        let ow4 = os.w.div_ceil(if wide { 8 } else { 4 });
        let u = |x: usize| x as u32;
        let params = ConvParams {
            ic: u(s.c), ih: u(s.h), iw: u(s.w), oc: u(os.c), oh: u(os.h), ow: u(os.w), groups: u(g), icpg: u(icpg),
            ocpg: u(ocpg), ocb: u(ocb), kh: u(kh), kw: u(kw), sh: u(c.stride.0), sw: u(c.stride.1), dh: u(c.dilation.0), dw: u(c.dilation.1),
            act: code, alpha: alpha.to_bits(), ow4: u(ow4), _pad: 0,
        };
        let tiles = os.h * ow4;
        let (kernel, y) = if wide { (shaders::CONV2D_WIDE, s.n * g * ocb / 4) } else { (shaders::CONV2D, s.n * g * ocb) };
        if y > 65535 {
            return Err(EngineError::Gpu(format!("{y} output channel blocks exceed one dispatch")));
        }
        // Kernel size as pipeline constants: the tap loops unroll.
        let constants: Vec<(&'static str, u32)> = if wide {
            vec![("KH", u(kh)), ("KW", u(kw)), ("SW", u(c.stride.1)), ("DW", u(c.dilation.1))]
        } else {
            vec![("KH", u(kh)), ("KW", u(kw))]
        };
        self.push_specialized(kernel, &constants, label, vec![x, wbuf, bbuf, out], params.words(), (u(tiles.div_ceil(64)), u(y), 1))
    }

    /// The device buffer holding graph input `i` (to share with another graph).
    pub fn input_buffer(&self, i: usize) -> Option<wgpu::Buffer> {
        self.graph.inputs.get(i).map(|v| self.buf(*v).clone())
    }

    /// Records all dispatches into one compute pass; returns the encoder.
    pub fn encode(&self, inputs: &[&[u8]]) -> Result<wgpu::CommandEncoder> {
        check_inputs(&self.graph, inputs)?;
        let opt: Vec<Option<&[u8]>> = inputs.iter().map(|b| Some(*b)).collect();
        self.encode_resident(&opt)
    }

    /// As `encode`, where `None` leaves an input as it is on the device.
    pub fn encode_resident(&self, inputs: &[Option<&[u8]>]) -> Result<wgpu::CommandEncoder> {
        if inputs.len() != self.graph.inputs.len() {
            return Err(EngineError::Input(format!("graph takes {} input(s), got {}", self.graph.inputs.len(), inputs.len())));
        }
        for (v, bytes) in self.graph.inputs.iter().zip(inputs) {
            let Some(bytes) = bytes else { continue };
            let want = self.graph.shape(*v).numel() * 4;
            if bytes.len() != want {
                return Err(EngineError::Input(format!("input has {} bytes, its shape {} needs {want}", bytes.len(), self.graph.shape(*v))));
            }
            self.ctx.queue.write_buffer(self.buf(*v), 0, bytes);
        }
        let mut encoder = self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("graph") });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("graph"), timestamp_writes: None });
            for d in &self.dispatches {
                pass.set_pipeline(&d.pipeline);
                pass.set_bind_group(0, &d.bind_group, &[]);
                pass.dispatch_workgroups(d.workgroups.0, d.workgroups.1, d.workgroups.2);
            }
        }
        Ok(encoder)
    }

    /// Wall time of every node, each submitted and waited for on its own
    /// (slower than `run`; for finding where the time goes).
    pub fn profile(&mut self, inputs: &[&[u8]]) -> Result<Vec<ProfileEntry>> {
        self.run(inputs)?;
        let mut out: Vec<ProfileEntry> = Vec::new();
        let mut last_node = usize::MAX;
        for d in &self.dispatches {
            let start = std::time::Instant::now();
            let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_pipeline(&d.pipeline);
                pass.set_bind_group(0, &d.bind_group, &[]);
                pass.dispatch_workgroups(d.workgroups.0, d.workgroups.1, d.workgroups.2);
            }
            self.ctx.queue.submit([encoder.finish()]);
            self.ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| EngineError::Gpu(format!("poll: {e}")))?;
            let node = &self.graph.nodes[d.node];
            match out.last_mut() {
                Some(last) if last_node == d.node => last.time += start.elapsed(),
                _ => out.push(ProfileEntry { label: node.label.clone(), op: node.op.name(), kernel: d.kernel, flops: node_flops(&self.graph, node), time: start.elapsed() }),
            }
            last_node = d.node;
        }
        Ok(out)
    }

    /// Uploads the inputs, runs every node in one submission, reads the outputs.
    pub fn run(&mut self, inputs: &[&[u8]]) -> Result<Vec<Vec<f32>>> {
        let opt: Vec<Option<&[u8]>> = inputs.iter().map(|b| Some(*b)).collect();
        self.run_resident(&opt)
    }

    /// As `run`, where `None` uses an input as it already is on the device.
    pub fn run_resident(&mut self, inputs: &[Option<&[u8]>]) -> Result<Vec<Vec<f32>>> {
        let encoder = self.encode_resident(inputs)?;
        let reads: Vec<(&wgpu::Buffer, u64)> =
            self.graph.outputs.iter().map(|v| (self.buf(*v), (self.graph.shape(*v).numel() * 4) as u64)).collect();
        let bytes = self.ctx.submit_and_read(encoder, &reads)?;
        Ok(bytes.iter().map(|b| bytemuck::pod_collect_to_vec::<u8, f32>(b)).collect())
    }
}
