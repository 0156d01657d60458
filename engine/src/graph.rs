//! The op graph: statically shaped NCHW f32 tensors and the ops between them.
//!
//! Models (native YOLOv8, ONNX imports) build a [`Graph`] once; a backend
//! compiles it (buffer plan, pipelines, weights upload) and runs it many
//! times. Nodes are appended in execution order, so the node list is already
//! a topological order.

use std::sync::Arc;

use crate::error::EngineError;

/// A 4-D NCHW shape. Lower-rank tensors use leading 1s (a vector of length
/// `k` is `[1, k, 1, 1]`; the YOLO output `1x84x8400` is `[1, 84, 1, 8400]`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Shape {
    pub n: usize,
    pub c: usize,
    pub h: usize,
    pub w: usize,
}

impl Shape {
    pub const fn new(n: usize, c: usize, h: usize, w: usize) -> Self {
        Self { n, c, h, w }
    }
    pub const fn numel(&self) -> usize {
        self.n * self.c * self.h * self.w
    }
    pub const fn hw(&self) -> usize {
        self.h * self.w
    }
}

impl std::fmt::Display for Shape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}x{}x{}", self.n, self.c, self.h, self.w)
    }
}

/// Activation fused into an op's output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Activation {
    None,
    Relu,
    LeakyRelu(f32),
    Silu,
    Sigmoid,
    Tanh,
}

impl Activation {
    /// Code and parameter as the WGSL kernels read them.
    pub(crate) fn code(self) -> (u32, f32) {
        match self {
            Activation::None => (0, 0.0),
            Activation::Relu => (1, 0.0),
            Activation::LeakyRelu(a) => (2, a),
            Activation::Silu => (3, 0.0),
            Activation::Sigmoid => (4, 0.0),
            Activation::Tanh => (5, 0.0),
        }
    }
    #[inline]
    pub fn apply(self, x: f32) -> f32 {
        match self {
            Activation::None => x,
            Activation::Relu => x.max(0.0),
            Activation::LeakyRelu(a) => {
                if x >= 0.0 {
                    x
                } else {
                    a * x
                }
            }
            Activation::Silu => x / (1.0 + (-x).exp()),
            Activation::Sigmoid => 1.0 / (1.0 + (-x).exp()),
            Activation::Tanh => x.tanh(),
        }
    }
}

/// Elementwise binary operators (numpy broadcasting over the 4-D shapes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinaryOp {
    Add,
    Sub,
    Mul,
    Div,
}

impl BinaryOp {
    /// Code as the WGSL kernel reads it.
    pub(crate) fn code(self) -> u32 {
        self as u32
    }
    #[inline]
    pub fn apply(self, a: f32, b: f32) -> f32 {
        match self {
            BinaryOp::Add => a + b,
            BinaryOp::Sub => a - b,
            BinaryOp::Mul => a * b,
            BinaryOp::Div => a / b,
        }
    }
}

/// Numpy broadcasting of two 4-D shapes, or why they do not broadcast.
pub fn broadcast(a: Shape, b: Shape) -> Result<Shape, String> {
    let dim = |x: usize, y: usize| match (x, y) {
        _ if x == y => Ok(x),
        (1, y) => Ok(y),
        (x, 1) => Ok(x),
        _ => Err(format!("shapes {a} and {b} do not broadcast")),
    };
    Ok(Shape::new(dim(a.n, b.n)?, dim(a.c, b.c)?, dim(a.h, b.h)?, dim(a.w, b.w)?))
}

/// Parameters of a 2-D convolution. Weights are `[oc, ic/groups, kh, kw]`.
#[derive(Clone, Debug)]
pub struct Conv2d {
    pub weight: Arc<Vec<f32>>,
    pub bias: Option<Arc<Vec<f32>>>,
    pub out_channels: usize,
    pub kernel: (usize, usize),
    pub stride: (usize, usize),
    /// Padding (top, left, bottom, right).
    pub padding: (usize, usize, usize, usize),
    pub dilation: (usize, usize),
    pub groups: usize,
    pub activation: Activation,
}

/// Inference batch normalisation, `gamma * (x - mean) / sqrt(var + eps) + beta`
/// per channel. Models record it as they find it; the rewrite pass folds it
/// into the convolution before it, or else turns it into a per-channel 1x1
/// depthwise convolution, so no backend runs it as such (the CPU reference
/// still can, for the rewrite's tests).
#[derive(Clone, Debug)]
pub struct BatchNorm {
    pub gamma: Arc<Vec<f32>>,
    pub beta: Arc<Vec<f32>>,
    pub mean: Arc<Vec<f32>>,
    pub var: Arc<Vec<f32>>,
    pub eps: f32,
}

impl BatchNorm {
    /// The per-channel affine map `x * scale + shift` it amounts to.
    pub fn scale_shift(&self) -> (Vec<f32>, Vec<f32>) {
        let scale: Vec<f32> = self.gamma.iter().zip(self.var.iter()).map(|(g, v)| g / (v + self.eps).sqrt()).collect();
        let shift = self.beta.iter().zip(self.mean.iter()).zip(&scale).map(|((b, m), s)| b - m * s).collect();
        (scale, shift)
    }

    pub fn channels(&self) -> usize {
        self.gamma.len()
    }
}

/// One source image of a letterbox batch: its size in pixels. Pixels are
/// packed RGBA8, images one after another, in the op's single input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImageSize {
    pub width: usize,
    pub height: usize,
}

/// Where a letterboxed image sits in the network input (for undoing it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LetterboxPlacement {
    /// Network pixels per source pixel, horizontally and vertically (equal
    /// for a letterbox, different for a stretch).
    pub scale_x: f32,
    pub scale_y: f32,
    pub pad_x: usize,
    pub pad_y: usize,
    pub new_width: usize,
    pub new_height: usize,
}

impl LetterboxPlacement {
    /// Ultralytics' letterbox: keep aspect, centre, round the resized size and
    /// the padding the way `LetterBox.__call__` does.
    pub fn compute(src: ImageSize, size: usize) -> Self {
        let r = (size as f64 / src.height as f64).min(size as f64 / src.width as f64);
        let new_width = ((src.width as f64 * r).round() as usize).clamp(1, size);
        let new_height = ((src.height as f64 * r).round() as usize).clamp(1, size);
        let dw = (size - new_width) as f64 / 2.0;
        let dh = (size - new_height) as f64 / 2.0;
        Self {
            scale_x: r as f32,
            scale_y: r as f32,
            pad_x: (dw - 0.1).round().max(0.0) as usize,
            pad_y: (dh - 0.1).round().max(0.0) as usize,
            new_width,
            new_height,
        }
    }
}

impl LetterboxPlacement {
    /// A plain resize to `size` x `size` (aspect not kept, no padding), the
    /// preprocessing of Yolo-FastestV2.
    pub fn stretch(src: ImageSize, size: usize) -> Self {
        Self {
            scale_x: size as f32 / src.width as f32,
            scale_y: size as f32 / src.height as f32,
            pad_x: 0,
            pad_y: 0,
            new_width: size,
            new_height: size,
        }
    }

    pub fn for_mode(src: ImageSize, size: usize, stretch: bool) -> Self {
        if stretch { Self::stretch(src, size) } else { Self::compute(src, size) }
    }
}

/// The ops of the engine. Each has a WGSL kernel in `shaders/` and a CPU
/// reference in `cpu/`.
#[derive(Clone, Debug)]
pub enum Op {
    /// A graph input; the host uploads its data on every run.
    Input,
    /// Zero-padded copy; the convolution kernels read pre-padded inputs so
    /// their inner loops carry no bounds checks.
    Pad { top: usize, left: usize, bottom: usize, right: usize, value: f32 },
    /// Per-channel batch normalisation (folded away by the rewrite pass).
    BatchNorm(BatchNorm),
    /// `act(conv(x) + bias)`, or with a second input (a residual of the
    /// output's shape, fused from a following Add) `act(conv(x) + bias + r)`.
    Conv2d(Conv2d),
    MaxPool { kernel: (usize, usize), stride: (usize, usize), padding: (usize, usize) },
    /// Nearest-neighbour upsampling by integer factors.
    Upsample { scale_h: usize, scale_w: usize },
    /// Concatenate inputs along channels.
    Concat,
    /// Channels `[start, start + len)` of the input.
    SliceChannels { start: usize, len: usize },
    /// ShuffleNet channel shuffle with `groups` groups.
    ChannelShuffle { groups: usize },
    /// Elementwise `a op b` with broadcasting.
    Binary(BinaryOp),
    /// `x * g + y` (inputs x, g, y) with `g` one value per (n, c) plane
    /// (`[N, C, 1, 1]`) and `y` of x's shape: OSNet's gated sum of streams
    /// in one pass (fused from a Mul and an Add by the ONNX importer).
    ScaleAdd,
    /// Average pooling; `count_include_pad` divides by the full window.
    AvgPool { kernel: (usize, usize), stride: (usize, usize), padding: (usize, usize), count_include_pad: bool },
    /// Mean over each (n, c) plane: `[N, C, H, W] -> [N, C, 1, 1]`.
    GlobalAvgPool,
    /// The same data under another shape: an alias of the input's buffer, no copy.
    Reshape { shape: Shape },
    /// Transpose of the row-major data seen as `dims` (at most 6) by `perm`
    /// (output axis i is input axis perm[i]); `shape` is how the result is
    /// stored.
    Permute { dims: Vec<usize>, perm: Vec<usize>, shape: Shape },
    Activation(Activation),
    /// Softmax over the channel axis at every (n, h, w).
    SoftmaxChannels,
    /// RGBA8 images -> letterboxed (or, with `stretch`, plainly resized),
    /// normalised `[N, 3, size, size]` input.
    Letterbox { images: Vec<ImageSize>, size: usize, pad_value: f32, stretch: bool },
    /// Person crops for re-id: inputs (packed RGBA8 `images`, a box table of
    /// `max_boxes` rows `[image, x1, y1, x2, y2, valid, 0, 0]`) ->
    /// `[max_boxes, 3, out_h, out_w]`, each box resized (Pillow bilinear)
    /// and normalised `(x/255 - mean) / std`; rows with `valid == 0` are zeros.
    CropResize { images: Vec<ImageSize>, max_boxes: usize, out_h: usize, out_w: usize, mean: [f32; 3], std: [f32; 3] },
    /// YOLOv8 Detect-head decode: per level `[N, 4*reg_max + nc, h, w]` ->
    /// `[N, 4 + nc, 1, anchors]` (DFL expectation with the checkpoint's
    /// projection weights, dist2bbox, class sigmoid).
    Yolov8Decode { strides: Vec<usize>, reg_max: usize, num_classes: usize, dfl: Arc<Vec<f32>> },
}

impl Op {
    pub fn name(&self) -> &'static str {
        match self {
            Op::Input => "input",
            Op::Pad { .. } => "pad",
            Op::Conv2d(_) => "conv2d",
            Op::BatchNorm(_) => "batch_norm",
            Op::MaxPool { .. } => "maxpool",
            Op::Upsample { .. } => "upsample",
            Op::Concat => "concat",
            Op::SliceChannels { .. } => "slice_channels",
            Op::ChannelShuffle { .. } => "channel_shuffle",
            Op::Binary(_) => "binary",
            Op::ScaleAdd => "scale_add",
            Op::AvgPool { .. } => "avgpool",
            Op::GlobalAvgPool => "global_avgpool",
            Op::Reshape { .. } => "reshape",
            Op::Permute { .. } => "permute",
            Op::Activation(_) => "activation",
            Op::SoftmaxChannels => "softmax",
            Op::Letterbox { .. } => "letterbox",
            Op::CropResize { .. } => "crop_resize",
            Op::Yolov8Decode { .. } => "yolov8_decode",
        }
    }
}

/// Identifies a tensor in a graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ValueId(pub usize);

#[derive(Clone, Debug)]
pub struct Node {
    pub op: Op,
    pub inputs: Vec<ValueId>,
    pub output: ValueId,
    /// Human-readable origin (weight prefix or ONNX node name) for errors and profiles.
    pub label: String,
}

/// A model as a list of nodes in execution order.
#[derive(Clone, Debug, Default)]
pub struct Graph {
    pub shapes: Vec<Shape>,
    pub nodes: Vec<Node>,
    pub inputs: Vec<ValueId>,
    pub outputs: Vec<ValueId>,
}

impl Graph {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn shape(&self, v: ValueId) -> Shape {
        self.shapes[v.0]
    }

    /// Declares a graph input of `shape` (for a letterbox, the packed image
    /// batch as `[1, 1, 1, total_pixels]`).
    pub fn input(&mut self, shape: Shape) -> ValueId {
        let v = self.push_value(shape);
        self.nodes.push(Node { op: Op::Input, inputs: vec![], output: v, label: format!("input{}", self.inputs.len()) });
        self.inputs.push(v);
        v
    }

    pub fn mark_output(&mut self, v: ValueId) {
        self.outputs.push(v);
    }

    fn push_value(&mut self, shape: Shape) -> ValueId {
        self.shapes.push(shape);
        ValueId(self.shapes.len() - 1)
    }

    /// Appends `op` on `inputs`, inferring and checking the output shape.
    pub fn push(&mut self, op: Op, inputs: &[ValueId], label: impl Into<String>) -> Result<ValueId, EngineError> {
        let label = label.into();
        let in_shapes: Vec<Shape> = inputs.iter().map(|&v| self.shape(v)).collect();
        let out = infer_shape(&op, &in_shapes).map_err(|reason| EngineError::Graph {
            node: label.clone(),
            op: op.name(),
            reason,
        })?;
        let output = self.push_value(out);
        self.nodes.push(Node { op, inputs: inputs.to_vec(), output, label });
        Ok(output)
    }

    /// Multiply-accumulates x2 of all convolutions: the FLOP count benchmarks report.
    pub fn conv_flops(&self) -> f64 {
        self.nodes
            .iter()
            .filter_map(|node| match &node.op {
                Op::Conv2d(c) => {
                    let out = self.shape(node.output);
                    let cin = self.shape(node.inputs[0]).c / c.groups;
                    Some(2.0 * out.numel() as f64 * (cin * c.kernel.0 * c.kernel.1) as f64)
                }
                _ => None,
            })
            .sum()
    }
}

fn expect_inputs(in_shapes: &[Shape], n: usize) -> Result<(), String> {
    if in_shapes.len() != n {
        return Err(format!("expects {n} input(s), got {}", in_shapes.len()));
    }
    Ok(())
}

fn infer_shape(op: &Op, ins: &[Shape]) -> Result<Shape, String> {
    match op {
        Op::Input => Err("inputs are created with Graph::input".into()),
        Op::Pad { top, left, bottom, right, .. } => {
            expect_inputs(ins, 1)?;
            let s = ins[0];
            Ok(Shape::new(s.n, s.c, s.h + top + bottom, s.w + left + right))
        }
        Op::Conv2d(c) => {
            if ins.len() != 1 && ins.len() != 2 {
                return Err(format!("expects 1 input (or 2 with a residual), got {}", ins.len()));
            }
            let s = ins[0];
            let (kh, kw) = c.kernel;
            if c.groups == 0 || !s.c.is_multiple_of(c.groups) || c.out_channels % c.groups != 0 {
                return Err(format!(
                    "groups {} must divide input channels {} and output channels {}",
                    c.groups, s.c, c.out_channels
                ));
            }
            let expect = c.out_channels * (s.c / c.groups) * kh * kw;
            if c.weight.len() != expect {
                return Err(format!(
                    "weight has {} values, expected {}x{}x{}x{} = {expect} for an input of {s}",
                    c.weight.len(),
                    c.out_channels,
                    s.c / c.groups,
                    kh,
                    kw
                ));
            }
            if let Some(b) = &c.bias {
                if b.len() != c.out_channels {
                    return Err(format!("bias has {} values, expected {}", b.len(), c.out_channels));
                }
            }
            if c.stride.0 == 0 || c.stride.1 == 0 || c.dilation.0 == 0 || c.dilation.1 == 0 {
                return Err("stride and dilation must be >= 1".into());
            }
            let (pt, pl, pb, pr) = c.padding;
            let eff_h = (kh - 1) * c.dilation.0 + 1;
            let eff_w = (kw - 1) * c.dilation.1 + 1;
            let ph = s.h + pt + pb;
            let pw = s.w + pl + pr;
            if ph < eff_h || pw < eff_w {
                return Err(format!("kernel {kh}x{kw} larger than padded input {ph}x{pw}"));
            }
            let out = Shape::new(s.n, c.out_channels, (ph - eff_h) / c.stride.0 + 1, (pw - eff_w) / c.stride.1 + 1);
            if let Some(r) = ins.get(1) {
                if *r != out {
                    return Err(format!("residual {r} does not have the output's shape {out}"));
                }
            }
            Ok(out)
        }
        Op::BatchNorm(bn) => {
            expect_inputs(ins, 1)?;
            let n = ins[0].c;
            if [&bn.gamma, &bn.beta, &bn.mean, &bn.var].iter().any(|p| p.len() != n) {
                return Err(format!("parameters of {}/{}/{}/{} values for {n} channels", bn.gamma.len(), bn.beta.len(), bn.mean.len(), bn.var.len()));
            }
            Ok(ins[0])
        }
        Op::MaxPool { kernel, stride, padding } | Op::AvgPool { kernel, stride, padding, .. } => {
            expect_inputs(ins, 1)?;
            let s = ins[0];
            let ph = s.h + 2 * padding.0;
            let pw = s.w + 2 * padding.1;
            if ph < kernel.0 || pw < kernel.1 || stride.0 == 0 || stride.1 == 0 {
                return Err(format!("pool {kernel:?} stride {stride:?} does not fit input {s}"));
            }
            Ok(Shape::new(s.n, s.c, (ph - kernel.0) / stride.0 + 1, (pw - kernel.1) / stride.1 + 1))
        }
        Op::Upsample { scale_h, scale_w } => {
            expect_inputs(ins, 1)?;
            let s = ins[0];
            Ok(Shape::new(s.n, s.c, s.h * scale_h, s.w * scale_w))
        }
        Op::Concat => {
            if ins.is_empty() {
                return Err("concat needs at least one input".into());
            }
            let first = ins[0];
            let mut c = 0;
            for s in ins {
                if (s.n, s.h, s.w) != (first.n, first.h, first.w) {
                    return Err(format!("concat inputs {first} and {s} differ outside channels"));
                }
                c += s.c;
            }
            Ok(Shape::new(first.n, c, first.h, first.w))
        }
        Op::SliceChannels { start, len } => {
            expect_inputs(ins, 1)?;
            let s = ins[0];
            if start + len > s.c || *len == 0 {
                return Err(format!("channels [{start}, {}) outside {s}", start + len));
            }
            Ok(Shape::new(s.n, *len, s.h, s.w))
        }
        Op::ChannelShuffle { groups } => {
            expect_inputs(ins, 1)?;
            if *groups == 0 || !ins[0].c.is_multiple_of(*groups) {
                return Err(format!("{groups} groups do not divide {} channels", ins[0].c));
            }
            Ok(ins[0])
        }
        Op::Binary(_) => {
            expect_inputs(ins, 2)?;
            broadcast(ins[0], ins[1])
        }
        Op::ScaleAdd => {
            expect_inputs(ins, 3)?;
            let (x, g, y) = (ins[0], ins[1], ins[2]);
            if g != Shape::new(x.n, x.c, 1, 1) || y != x {
                return Err(format!("x {x}, gate {g}, addend {y}: the gate must be {}x{}x1x1 and the addend x's shape", x.n, x.c));
            }
            Ok(x)
        }
        Op::GlobalAvgPool => {
            expect_inputs(ins, 1)?;
            Ok(Shape::new(ins[0].n, ins[0].c, 1, 1))
        }
        Op::Reshape { shape } => {
            expect_inputs(ins, 1)?;
            if shape.numel() != ins[0].numel() {
                return Err(format!("cannot reshape {} ({} values) to {shape}", ins[0], ins[0].numel()));
            }
            Ok(*shape)
        }
        Op::Permute { dims, perm, shape } => {
            expect_inputs(ins, 1)?;
            let mut sorted = perm.clone();
            sorted.sort_unstable();
            if dims.len() > 6 || perm.len() != dims.len() || sorted != (0..dims.len()).collect::<Vec<_>>() {
                return Err(format!("perm {perm:?} is not a permutation of {} axes (at most 6)", dims.len()));
            }
            let n: usize = dims.iter().product();
            if n != ins[0].numel() || shape.numel() != n {
                return Err(format!("dims {dims:?} / shape {shape} do not match input {}", ins[0]));
            }
            Ok(*shape)
        }
        Op::Activation(_) | Op::SoftmaxChannels => {
            expect_inputs(ins, 1)?;
            Ok(ins[0])
        }
        Op::Letterbox { images, size, .. } => {
            expect_inputs(ins, 1)?;
            let total: usize = images.iter().map(|i| i.width * i.height).sum();
            if images.is_empty() || ins[0].numel() != total {
                return Err(format!("packed input has {} pixels, images need {total}", ins[0].numel()));
            }
            Ok(Shape::new(images.len(), 3, *size, *size))
        }
        Op::CropResize { images, max_boxes, out_h, out_w, .. } => {
            expect_inputs(ins, 2)?;
            let total: usize = images.iter().map(|i| i.width * i.height).sum();
            if images.is_empty() || ins[0].numel() != total || ins[1].numel() != 8 * max_boxes || *out_h == 0 || *out_w == 0 {
                return Err(format!("inputs {} / {} do not fit {} images and {max_boxes} boxes", ins[0], ins[1], images.len()));
            }
            Ok(Shape::new(*max_boxes, 3, *out_h, *out_w))
        }
        Op::Yolov8Decode { strides, reg_max, num_classes, dfl } => {
            if dfl.len() != *reg_max {
                return Err(format!("DFL projection has {} weights, expected reg_max {reg_max}", dfl.len()));
            }
            if ins.is_empty() || ins.len() != strides.len() || ins.len() > 3 {
                return Err(format!("expects one input per stride (1..=3), got {} for {strides:?}", ins.len()));
            }
            let mut anchors = 0;
            for s in ins {
                if s.c != 4 * reg_max + num_classes || s.n != ins[0].n {
                    return Err(format!("level {s} does not have 4*{reg_max}+{num_classes} channels"));
                }
                anchors += s.hw();
            }
            Ok(Shape::new(ins[0].n, 4 + num_classes, 1, anchors))
        }
    }
}
