//! Every WGSL kernel of the engine, assembled as the GPU backend compiles it.
//! Kernels get their prelude snippets prepended (`activation.wgsl` for
//! fused activations, `resample.wgsl` for Pillow-style resizing,
//! `flat_io.wgsl` for the bindings and flat index of element kernels).

/// A compute kernel: a name for pipelines and errors, its WGSL source, and entry point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Kernel {
    pub name: &'static str,
    pub file: &'static str,
    pub entry: &'static str,
    /// Snippets prepended to the file (shared WGSL functions).
    pub prelude: &'static [&'static str],
}

macro_rules! shader {
    ($file:literal) => {
        include_str!(concat!("../../shaders/", $file))
    };
}

pub const CONV2D: Kernel = Kernel { name: "conv2d", file: "conv2d.wgsl", entry: "main", prelude: &["activation.wgsl", "conv_common.wgsl"] };
pub const CONV2D_WIDE: Kernel = Kernel { name: "conv2d_wide", file: "conv2d_wide.wgsl", entry: "main", prelude: &["activation.wgsl", "conv_common.wgsl"] };
pub const CONV2D_DEPTHWISE: Kernel =
    Kernel { name: "conv2d_depthwise", file: "conv2d_depthwise.wgsl", entry: "main", prelude: &["activation.wgsl"] };
pub const CONV2D_POINTWISE: Kernel =
    Kernel { name: "conv2d_pointwise", file: "conv2d_pointwise.wgsl", entry: "main", prelude: &["activation.wgsl"] };
pub const CONV2D_FC: Kernel = Kernel { name: "conv2d_fc", file: "conv2d_fc.wgsl", entry: "main", prelude: &["activation.wgsl"] };
pub const GEMM: Kernel = Kernel { name: "gemm", file: "gemm.wgsl", entry: "main", prelude: &[] };
pub const PAD: Kernel = Kernel { name: "pad", file: "pad.wgsl", entry: "main", prelude: &["flat_io.wgsl"] };
pub const MAXPOOL: Kernel = Kernel { name: "maxpool", file: "pool.wgsl", entry: "max_pool", prelude: &[] };
pub const AVGPOOL: Kernel = Kernel { name: "avgpool", file: "pool.wgsl", entry: "avg_pool", prelude: &[] };
pub const GLOBAL_AVGPOOL: Kernel = Kernel { name: "global_avgpool", file: "global_pool.wgsl", entry: "main", prelude: &["flat_io.wgsl"] };
pub const PERMUTE: Kernel = Kernel { name: "permute", file: "permute.wgsl", entry: "main", prelude: &[] };
pub const UPSAMPLE: Kernel = Kernel { name: "upsample", file: "upsample.wgsl", entry: "main", prelude: &["flat_io.wgsl"] };
pub const COPY_CHANNELS: Kernel = Kernel { name: "copy_channels", file: "channels.wgsl", entry: "copy", prelude: &[] };
pub const CHANNEL_SHUFFLE: Kernel = Kernel { name: "channel_shuffle", file: "channels.wgsl", entry: "shuffle", prelude: &[] };
pub const BINARY: Kernel = Kernel { name: "binary", file: "elementwise.wgsl", entry: "main", prelude: &[] };
pub const SCALE_ADD: Kernel = Kernel { name: "scale_add", file: "scale_add.wgsl", entry: "main", prelude: &[] };
pub const ACTIVATION_OP: Kernel = Kernel { name: "activation", file: "activation_op.wgsl", entry: "main", prelude: &["activation.wgsl", "flat_io.wgsl"] };
pub const SOFTMAX: Kernel = Kernel { name: "softmax", file: "softmax.wgsl", entry: "main", prelude: &["flat_io.wgsl"] };
pub const LETTERBOX: Kernel = Kernel { name: "letterbox", file: "letterbox.wgsl", entry: "main", prelude: &["resample.wgsl"] };
pub const CROP_RESIZE: Kernel = Kernel { name: "crop_resize", file: "crop_resize.wgsl", entry: "main", prelude: &["resample.wgsl"] };
pub const LIDAR_GATHER: Kernel = Kernel { name: "lidar_gather", file: "lidar_project.wgsl", entry: "gather", prelude: &[] };
pub const LIDAR_PROJECT: Kernel = Kernel { name: "lidar_project", file: "lidar_project.wgsl", entry: "project", prelude: &[] };
pub const NDT_ACCUMULATE: Kernel = Kernel { name: "ndt_accumulate", file: "ndt_score.wgsl", entry: "accumulate", prelude: &[] };
pub const NDT_REDUCE: Kernel = Kernel { name: "ndt_reduce", file: "ndt_score.wgsl", entry: "reduce", prelude: &[] };
pub const YOLOV8_DECODE: Kernel = Kernel { name: "yolov8_decode", file: "yolov8_decode.wgsl", entry: "main", prelude: &[] };

/// All kernels (the naga validation test walks this list and checks that it
/// covers every file in `shaders/`).
pub const ALL: &[Kernel] =
    &[
    CONV2D, CONV2D_WIDE, CONV2D_DEPTHWISE, CONV2D_POINTWISE, CONV2D_FC, GEMM, PAD, MAXPOOL, AVGPOOL, GLOBAL_AVGPOOL, PERMUTE, UPSAMPLE, COPY_CHANNELS, CHANNEL_SHUFFLE, BINARY, SCALE_ADD,
    ACTIVATION_OP, SOFTMAX, LETTERBOX, CROP_RESIZE, YOLOV8_DECODE, LIDAR_GATHER, LIDAR_PROJECT,
    NDT_ACCUMULATE, NDT_REDUCE,
];

/// Files that are snippets prepended to kernels rather than kernels themselves.
pub const SNIPPETS: &[&str] = &["activation.wgsl", "resample.wgsl", "conv_common.wgsl", "flat_io.wgsl"];

fn file_source(file: &str) -> &'static str {
    match file {
        "conv2d.wgsl" => shader!("conv2d.wgsl"),
        "conv2d_wide.wgsl" => shader!("conv2d_wide.wgsl"),
        "conv2d_depthwise.wgsl" => shader!("conv2d_depthwise.wgsl"),
        "conv2d_pointwise.wgsl" => shader!("conv2d_pointwise.wgsl"),
        "conv2d_fc.wgsl" => shader!("conv2d_fc.wgsl"),
        "gemm.wgsl" => shader!("gemm.wgsl"),
        "pad.wgsl" => shader!("pad.wgsl"),
        "pool.wgsl" => shader!("pool.wgsl"),
        "global_pool.wgsl" => shader!("global_pool.wgsl"),
        "permute.wgsl" => shader!("permute.wgsl"),
        "upsample.wgsl" => shader!("upsample.wgsl"),
        "channels.wgsl" => shader!("channels.wgsl"),
        "elementwise.wgsl" => shader!("elementwise.wgsl"),
        "scale_add.wgsl" => shader!("scale_add.wgsl"),
        "activation_op.wgsl" => shader!("activation_op.wgsl"),
        "softmax.wgsl" => shader!("softmax.wgsl"),
        "letterbox.wgsl" => shader!("letterbox.wgsl"),
        "crop_resize.wgsl" => shader!("crop_resize.wgsl"),
        "lidar_project.wgsl" => shader!("lidar_project.wgsl"),
        "yolov8_decode.wgsl" => shader!("yolov8_decode.wgsl"),
        "ndt_score.wgsl" => shader!("ndt_score.wgsl"),
        "activation.wgsl" => shader!("activation.wgsl"),
        "resample.wgsl" => shader!("resample.wgsl"),
        "conv_common.wgsl" => shader!("conv_common.wgsl"),
        "flat_io.wgsl" => shader!("flat_io.wgsl"),
        other => panic!("no shader file {other} is compiled into the engine"),
    }
}

impl Kernel {
    /// The complete WGSL module of this kernel.
    pub fn source(&self) -> String {
        let mut src: String = self.prelude.iter().map(|p| format!("{}\n", file_source(p))).collect();
        src.push_str(file_source(self.file));
        src
    }
}
