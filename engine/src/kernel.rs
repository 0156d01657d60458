//! The kernel that computes each op, as a value: picked per layer from its
//! shape when a graph is compiled (as burn's `ConvStrategy`), recorded in
//! the compiled graph and printed by profiles, so a reader sees which kernel
//! ran and why.

use crate::graph::{Conv2d, Graph, Node, Op, Shape};

/// How a convolution is computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ConvKernel {
    /// One input and one output channel per group: a sliding window over
    /// each plane (GEMM would be a 1-row product per channel).
    Depthwise,
    /// 1x1, stride 1, no padding: the input planes are the GEMM's right-hand
    /// matrix as they lie, no im2col.
    PointwiseGemm,
    /// 1x1 over 1x1 planes (a fully connected layer): one matrix-vector
    /// product per image.
    FullyConnected,
    /// im2col of an L2-sized block of output pixels, then GEMM.
    Im2colGemm,
    /// As [`ConvKernel::PointwiseGemm`] on the packed-weight micro-kernel
    /// (`cpu::gemm`: AVX-512 or AVX2 + FMA, chosen at run time).
    PointwisePacked,
    /// As [`ConvKernel::Im2colGemm`] on the packed-weight micro-kernel.
    Im2colPacked,
    /// GPU: a 4-output-channel register tile over pre-padded input (conv2d.wgsl).
    Tile4,
    /// GPU: a 16-output-channel x 8-pixel register tile (conv2d_wide.wgsl).
    Tile16,
}

impl ConvKernel {
    pub fn name(self) -> &'static str {
        match self {
            ConvKernel::Depthwise => "depthwise",
            ConvKernel::PointwiseGemm => "pointwise-gemm",
            ConvKernel::FullyConnected => "fully-connected",
            ConvKernel::Im2colGemm => "im2col-gemm",
            ConvKernel::PointwisePacked => "pointwise-packed",
            ConvKernel::Im2colPacked => "im2col-packed",
            ConvKernel::Tile4 => "tile4",
            ConvKernel::Tile16 => "tile16",
        }
    }
}

/// Whether a convolution has one input and one output channel per group.
pub fn is_depthwise(c: &Conv2d, input: Shape) -> bool {
    c.groups == input.c && c.out_channels == input.c
}

/// 1x1 kernel, stride 1, no padding, one group.
pub fn is_unit(c: &Conv2d) -> bool {
    c.kernel == (1, 1) && c.stride == (1, 1) && c.padding == (0, 0, 0, 0) && c.groups == 1
}

/// The CPU backend's choice for a convolution of `input`: the direct
/// depthwise kernel where GEMM would be one row per channel; a matrix-vector
/// product for 1x1 planes; otherwise GEMM on matrixmultiply, or, when
/// `SHEEPDOG_CPU_GEMM=packed` asks for it, on the packed-weight
/// micro-kernel of `cpu::gemm` (weights packed once at compile time, depth
/// blocked for L1) where the CPU has AVX2 + FMA or AVX-512 and a group has
/// at least 4 output channels (most of a 6-row panel filled). It is opt-in
/// because it does not yet beat matrixmultiply here (see `cpu::gemm::requested`).
pub fn choose_cpu(c: &Conv2d, input: Shape) -> ConvKernel {
    let groups = c.groups.max(1);
    let one_per_group = input.c / groups == 1 && c.out_channels / groups == 1;
    let packed = crate::cpu::gemm::available() && crate::cpu::gemm::requested() && c.out_channels / groups >= 4;
    let pointwise = c.kernel == (1, 1) && c.stride == (1, 1) && c.padding == (0, 0, 0, 0);
    match () {
        _ if one_per_group => ConvKernel::Depthwise,
        _ if is_unit(c) && input.hw() == 1 => ConvKernel::FullyConnected,
        _ if pointwise && packed => ConvKernel::PointwisePacked,
        _ if pointwise => ConvKernel::PointwiseGemm,
        _ if packed => ConvKernel::Im2colPacked,
        _ => ConvKernel::Im2colGemm,
    }
}

/// The GPU backend's choice for a convolution of `input` (already lowered:
/// only depthwise convolutions still carry padding).
pub fn choose_gpu(c: &Conv2d, input: Shape) -> ConvKernel {
    if is_depthwise(c, input) {
        ConvKernel::Depthwise
    } else if is_unit(c) && input.hw().is_multiple_of(4) {
        // Its loads are vec4 along the pixels.
        ConvKernel::PointwiseGemm
    } else if is_unit(c) && input.hw() == 1 {
        ConvKernel::FullyConnected
    } else if c.out_channels / c.groups.max(1) >= 16 {
        ConvKernel::Tile16
    } else {
        ConvKernel::Tile4
    }
}

/// Floating-point operations of one node: 2 per multiply-accumulate of a
/// convolution, one per output element and tap for pools, one per output
/// element for elementwise ops, none for copies and views.
pub fn node_flops(g: &Graph, node: &Node) -> f64 {
    let out = g.shape(node.output).numel() as f64;
    match &node.op {
        Op::Conv2d(c) => {
            let cin = g.shape(node.inputs[0]).c / c.groups.max(1);
            2.0 * out * (cin * c.kernel.0 * c.kernel.1) as f64
        }
        Op::MaxPool { kernel, .. } | Op::AvgPool { kernel, .. } => out * (kernel.0 * kernel.1) as f64,
        Op::GlobalAvgPool => g.shape(node.inputs[0]).numel() as f64,
        Op::Binary(_) | Op::Activation(_) | Op::BatchNorm(_) | Op::SoftmaxChannels => out,
        Op::ScaleAdd => 2.0 * out,
        _ => 0.0,
    }
}

/// One node's line of a profile.
#[derive(Clone, Debug)]
pub struct ProfileEntry {
    /// The node's label (weight prefix or ONNX node name).
    pub label: String,
    pub op: &'static str,
    /// The kernel that ran: a convolution's [`ConvKernel`] name, else the op's.
    pub kernel: &'static str,
    pub flops: f64,
    pub time: std::time::Duration,
}

impl ProfileEntry {
    pub fn gflops_per_s(&self) -> f64 {
        let s = self.time.as_secs_f64();
        if s > 0.0 { self.flops / s / 1e9 } else { 0.0 }
    }
}
