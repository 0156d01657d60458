//! The uniforms of the WGSL kernels as `#[repr(C)]` Pod structs, one per
//! WGSL `struct Params`, field for field: a dispatch fills named fields
//! instead of a positional `u32` array, and `engine/tests/shaders_validate.rs`
//! checks with naga that every struct here has the WGSL struct's member
//! names, offsets and size.

use crate::shaders::{self, Kernel};

/// The WGSL scalar type a Rust field type mirrors (the layout test checks it).
pub trait WgslScalar {
    const WGSL: &'static str;
}
impl WgslScalar for u32 {
    const WGSL: &'static str = "u32";
}
impl WgslScalar for f32 {
    const WGSL: &'static str = "f32";
}

/// A uniform block mirrored from the WGSL `struct Params` of `KERNELS`.
pub trait Uniform: bytemuck::Pod {
    /// The kernels whose `Params` this struct mirrors.
    const KERNELS: &'static [Kernel];
    /// Every field's name, byte offset and WGSL scalar type, in declaration order.
    fn fields() -> Vec<(&'static str, usize, &'static str)>;
    /// The words handed to the uniform buffer.
    fn words(&self) -> &[u32] {
        bytemuck::cast_slice(std::slice::from_ref(self))
    }
}

/// A field's type: `u32` unless stated (`mean_r: f32`).
macro_rules! field_ty {
    () => {
        u32
    };
    ($t:ty) => {
        $t
    };
}

/// Declares a uniform struct of scalar fields (`u32` unless typed) and its field table.
macro_rules! uniform {
    ($(#[$m:meta])* $name:ident for [$($kernel:expr),+ $(,)?] { $($field:ident $(: $ty:ty)?),* $(,)? }) => {
        $(#[$m])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
        pub struct $name { $(pub $field: field_ty!($($ty)?)),* }
        impl Uniform for $name {
            const KERNELS: &'static [Kernel] = &[$($kernel),+];
            fn fields() -> Vec<(&'static str, usize, &'static str)> {
                vec![$((stringify!($field), std::mem::offset_of!($name, $field), <field_ty!($($ty)?) as WgslScalar>::WGSL)),*]
            }
        }
    };
}

uniform! {
    /// conv2d.wgsl and conv2d_wide.wgsl (conv_common.wgsl): input and output
    /// sizes, groups, the output-channel blocks, kernel, stride, dilation,
    /// activation (code, alpha bits) and column tiles per output row.
    ConvParams for [shaders::CONV2D, shaders::CONV2D_WIDE] {
        ic, ih, iw, oc, oh, ow, groups, icpg, ocpg, ocb, kh, kw, sh, sw, dh, dw, act, alpha, ow4, _pad,
    }
}

uniform! {
    /// conv2d_depthwise.wgsl: two output rows of 8 columns per invocation;
    /// `tiles` = ceil(oh / 2) * tiles_x.
    DepthwiseParams for [shaders::CONV2D_DEPTHWISE] {
        c, ih, iw, oh, ow, pt, pl, tiles_x, act, alpha, planes, tiles,
    }
}

uniform! {
    /// conv2d_pointwise.wgsl: `hw4` = hw / 4, `ocb` = padded oc / 4,
    /// `blocks` = ceil(hw4 / 4) per image, `total` = n * blocks.
    PointwiseParams for [shaders::CONV2D_POINTWISE] {
        ic, oc, hw4, ocb, blocks, total, act, alpha,
    }
}

uniform! {
    /// conv2d_fc.wgsl: `ocb` = padded oc / 4.
    FcParams for [shaders::CONV2D_FC] {
        n, ic, oc, ocb, act, alpha, _p0, _p1,
    }
}

uniform! {
    /// pad.wgsl: `value` is the pad value's f32 bits.
    PadParams for [shaders::PAD] {
        h, w, oh, ow, top, left, total, value,
    }
}

uniform! {
    /// upsample.wgsl (nearest, integer scales).
    UpsampleParams for [shaders::UPSAMPLE] {
        h, w, sh, sw, total, _p0, _p1, _p2,
    }
}

uniform! {
    /// pool.wgsl (max and average): `rows` = planes x oh and `quads` =
    /// ceil(ow / 4) for the max pool's 4 outputs per invocation.
    PoolParams for [shaders::MAXPOOL, shaders::AVGPOOL] {
        h, w, oh, ow, kh, kw, sh, sw, ph, pw, total, count_include_pad, rows, quads, _p0, _p1,
    }
}

uniform! {
    /// channels.wgsl (copy and shuffle): `quads` = ceil(hw / 4) invocations per plane.
    ChannelsParams for [shaders::COPY_CHANNELS, shaders::CHANNEL_SHUFFLE] {
        n, hw, src_c, src_c0, dst_c, dst_c0, count, groups, quads, _p0, _p1, _p2,
    }
}

uniform! {
    /// elementwise.wgsl: `a_mode` / `b_mode` say how an operand's pixel
    /// offset follows from the output pixel (0 general, 1 the full plane, 2
    /// broadcast), then each operand's element strides per axis (n, c, h,
    /// w), 0 where broadcast; `quads` = ceil(hw / 4).
    BinaryParams for [shaders::BINARY] {
        planes, op, c, w, hw, a_mode, b_mode, quads, a_n, a_c, a_h, a_w, b_n, b_c, b_h, b_w,
    }
}

uniform! {
    /// scale_add.wgsl: `quads` = ceil(hw / 4).
    ScaleAddParams for [shaders::SCALE_ADD] {
        planes, hw, quads, _pad,
    }
}

uniform! {
    /// global_pool.wgsl.
    GlobalPoolParams for [shaders::GLOBAL_AVGPOOL] {
        planes, hw, _p0, _p1,
    }
}

uniform! {
    /// activation_op.wgsl: activation code and alpha bits.
    ActivationParams for [shaders::ACTIVATION_OP] {
        total, act, alpha, _pad,
    }
}

uniform! {
    /// softmax.wgsl (over channels).
    SoftmaxParams for [shaders::SOFTMAX] {
        n, c, hw, _pad,
    }
}

uniform! {
    /// permute.wgsl: the output's dims and the input strides of each
    /// output axis, rank at most 6.
    PermuteParams for [shaders::PERMUTE] {
        total, rank, _p0, _p1, d0, d1, d2, d3, d4, d5, _p2, _p3, s0, s1, s2, s3, s4, s5, _p4, _p5,
    }
}

uniform! {
    /// letterbox.wgsl: `pad_value` is the pad value's f32 bits.
    LetterboxParams for [shaders::LETTERBOX] {
        size, count, pad_value, _pad,
    }
}

uniform! {
    /// crop_resize.wgsl: crop size, box slots, images, per-channel mean and std.
    CropParams for [shaders::CROP_RESIZE] {
        out_h, out_w, boxes, images,
        mean_r: f32, mean_g: f32, mean_b: f32, _p0: f32,
        std_r: f32, std_g: f32, std_b: f32, _p1: f32,
    }
}

uniform! {
    /// yolov8_decode.wgsl: up to three levels (width, height, stride each).
    DecodeParams for [shaders::YOLOV8_DECODE] {
        n, levels, reg_max, nc, w0, h0, s0, w1, h1, s1, w2, h2, s2, anchors, _p0, _p1,
    }
}

uniform! {
    /// gemm.wgsl: `C (m x n) = A (m x k) * B (k x n)`.
    GemmParams for [shaders::GEMM] {
        m, n, k, _pad,
    }
}

uniform! {
    /// lidar_project.wgsl (both entry points): `with_depth` 1 builds the
    /// depth images and the touched list, 0 the box depths alone.
    LidarParams for [shaders::LIDAR_PROJECT, shaders::LIDAR_GATHER] {
        points, cameras, boxes, cap, with_depth, touched_cap, gather_threads, project_threads,
    }
}

/// One uniform struct as the layout test sees it: name, fields (name,
/// offset, WGSL type), size in bytes and the kernels that declare it.
pub type UniformLayout = (&'static str, Vec<(&'static str, usize, &'static str)>, usize, &'static [Kernel]);

/// Every uniform struct's name, field table, size and kernels, for the
/// layout test.
pub fn all() -> Vec<UniformLayout> {
    fn one<U: Uniform>(name: &'static str) -> UniformLayout {
        (name, U::fields(), std::mem::size_of::<U>(), U::KERNELS)
    }
    vec![
        one::<ConvParams>("ConvParams"),
        one::<DepthwiseParams>("DepthwiseParams"),
        one::<PointwiseParams>("PointwiseParams"),
        one::<FcParams>("FcParams"),
        one::<PadParams>("PadParams"),
        one::<UpsampleParams>("UpsampleParams"),
        one::<PoolParams>("PoolParams"),
        one::<ChannelsParams>("ChannelsParams"),
        one::<BinaryParams>("BinaryParams"),
        one::<ScaleAddParams>("ScaleAddParams"),
        one::<GlobalPoolParams>("GlobalPoolParams"),
        one::<ActivationParams>("ActivationParams"),
        one::<SoftmaxParams>("SoftmaxParams"),
        one::<PermuteParams>("PermuteParams"),
        one::<LetterboxParams>("LetterboxParams"),
        one::<CropParams>("CropParams"),
        one::<DecodeParams>("DecodeParams"),
        one::<GemmParams>("GemmParams"),
        one::<LidarParams>("LidarParams"),
    ]
}
