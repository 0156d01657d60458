//! Every op on every backend against a naive float64 reference written
//! here (independent of the CPU backend's im2col/GEMM code): relative L2
//! error < 1e-5 on random inputs of awkward sizes.

mod common;

use std::sync::Arc;

use common::{random, rel_l2};
use sheepdog_engine::graph::{ImageSize, LetterboxPlacement};
use sheepdog_engine::graph::BinaryOp;
use sheepdog_engine::{Activation, BackendKind, Conv2d, Device, Graph, Op, Shape};

const TOL: f64 = 1e-5;

fn run_op(dev: &Device, op: Op, inputs: &[(Shape, Vec<f32>)]) -> (Shape, Vec<f32>) {
    let mut g = Graph::new();
    let ids: Vec<_> = inputs.iter().map(|(s, _)| g.input(*s)).collect();
    let out = g.push(op, &ids, "op").expect("valid op");
    g.mark_output(out);
    let mut compiled = dev.compile(&g).expect("compile");
    let bytes: Vec<&[u8]> = inputs.iter().map(|(_, d)| bytemuck::cast_slice(d.as_slice())).collect();
    let mut res = compiled.run(&bytes).expect("run");
    (g.shape(out), res.remove(0))
}

fn act64(a: Activation, x: f64) -> f64 {
    match a {
        Activation::None => x,
        Activation::Relu => x.max(0.0),
        Activation::LeakyRelu(al) => if x >= 0.0 { x } else { al as f64 * x },
        Activation::Silu => x / (1.0 + (-x).exp()),
        Activation::Sigmoid => 1.0 / (1.0 + (-x).exp()),
        Activation::Tanh => x.tanh(),
    }
}

/// Direct convolution in f64.
fn conv_ref(x: &[f32], s: Shape, c: &Conv2d) -> Vec<f32> {
    let (kh, kw) = c.kernel;
    let (pt, pl, pb, pr) = c.padding;
    let oh = (s.h + pt + pb - ((kh - 1) * c.dilation.0 + 1)) / c.stride.0 + 1;
    let ow = (s.w + pl + pr - ((kw - 1) * c.dilation.1 + 1)) / c.stride.1 + 1;
    let icpg = s.c / c.groups;
    let ocpg = c.out_channels / c.groups;
    let mut out = vec![0.0; s.n * c.out_channels * oh * ow];
    for n in 0..s.n {
        for oc in 0..c.out_channels {
            let g = oc / ocpg;
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut acc = c.bias.as_ref().map_or(0.0, |b| b[oc] as f64);
                    for icl in 0..icpg {
                        let ic = g * icpg + icl;
                        for ky in 0..kh {
                            for kx in 0..kw {
                                let iy = (oy * c.stride.0 + ky * c.dilation.0) as isize - pt as isize;
                                let ix = (ox * c.stride.1 + kx * c.dilation.1) as isize - pl as isize;
                                if iy < 0 || ix < 0 || iy as usize >= s.h || ix as usize >= s.w {
                                    continue;
                                }
                                let xv = x[((n * s.c + ic) * s.h + iy as usize) * s.w + ix as usize] as f64;
                                let wv = c.weight[((oc * icpg + icl) * kh + ky) * kw + kx] as f64;
                                acc += xv * wv;
                            }
                        }
                    }
                    out[((n * c.out_channels + oc) * oh + oy) * ow + ox] = act64(c.activation, acc) as f32;
                }
            }
        }
    }
    out
}

struct ConvCase {
    n: usize,
    ic: usize,
    h: usize,
    w: usize,
    oc: usize,
    k: (usize, usize),
    stride: (usize, usize),
    pad: (usize, usize, usize, usize),
    dilation: (usize, usize),
    groups: usize,
    act: Activation,
}

/// The conv of `case` with random weights and bias (seeds `seed + 1`, `seed + 2`).
fn random_conv(case: &ConvCase, seed: u64, activation: Activation) -> Conv2d {
    Conv2d {
        weight: Arc::new(random(case.oc * case.ic / case.groups * case.k.0 * case.k.1, seed + 1)),
        bias: Some(Arc::new(random(case.oc, seed + 2))),
        out_channels: case.oc,
        kernel: case.k,
        stride: case.stride,
        padding: case.pad,
        dilation: case.dilation,
        groups: case.groups,
        activation,
    }
}

fn check_conv(dev: &Device, case: ConvCase, seed: u64) {
    let s = Shape::new(case.n, case.ic, case.h, case.w);
    let x = random(s.numel(), seed);
    let conv = random_conv(&case, seed, case.act);
    let want = conv_ref(&x, s, &conv);
    let (_, got) = run_op(dev, Op::Conv2d(conv), &[(s, x)]);
    let err = rel_l2(&got, &want);
    assert!(err < TOL, "conv rel L2 {err:e} on {}", dev.adapter_name());
}

/// A conv with a fused residual: `act(conv(x) + bias + r)` against the f64
/// conv reference plus the residual added in f64.
fn check_conv_residual(dev: &Device, case: ConvCase, seed: u64) {
    let s = Shape::new(case.n, case.ic, case.h, case.w);
    let x = random(s.numel(), seed);
    let conv = random_conv(&case, seed, Activation::None);
    let linear = conv_ref(&x, s, &conv);
    let residual = random(linear.len(), seed + 3);
    let want: Vec<f32> = linear.iter().zip(&residual).map(|(&y, &r)| act64(case.act, y as f64 + r as f64) as f32).collect();
    let mut g = Graph::new();
    let xi = g.input(s);
    let conv = Conv2d { activation: case.act, ..conv };
    let os = {
        let mut probe = Graph::new();
        let pi = probe.input(s);
        let po = probe.push(Op::Conv2d(conv.clone()), &[pi], "probe").expect("valid conv");
        probe.shape(po)
    };
    let ri = g.input(os);
    let out = g.push(Op::Conv2d(conv), &[xi, ri], "conv_residual").expect("valid conv with residual");
    g.mark_output(out);
    let mut compiled = dev.compile(&g).expect("compile");
    let got = compiled.run(&[bytemuck::cast_slice(x.as_slice()), bytemuck::cast_slice(residual.as_slice())]).expect("run").remove(0);
    let err = rel_l2(&got, &want);
    assert!(err < TOL, "conv + residual rel L2 {err:e} on {}", dev.adapter_name());
}

#[allow(clippy::too_many_arguments)]
fn conv_case(n: usize, ic: usize, h: usize, w: usize, oc: usize, k: usize, stride: usize, pad: usize, groups: usize, act: Activation) -> ConvCase {
    ConvCase { n, ic, h, w, oc, k: (k, k), stride: (stride, stride), pad: (pad, pad, pad, pad), dilation: (1, 1), groups, act }
}

fn sizes_ref_maxpool(x: &[f32], s: Shape, k: usize, st: usize, p: usize) -> Vec<f32> {
    let oh = (s.h + 2 * p - k) / st + 1;
    let ow = (s.w + 2 * p - k) / st + 1;
    let mut out = Vec::new();
    for plane in 0..s.n * s.c {
        for oy in 0..oh {
            for ox in 0..ow {
                let mut m = f32::NEG_INFINITY;
                for ky in 0..k {
                    for kx in 0..k {
                        let (iy, ix) = ((oy * st + ky) as isize - p as isize, (ox * st + kx) as isize - p as isize);
                        if iy >= 0 && ix >= 0 && (iy as usize) < s.h && (ix as usize) < s.w {
                            m = m.max(x[plane * s.hw() + iy as usize * s.w + ix as usize]);
                        }
                    }
                }
                out.push(m);
            }
        }
    }
    out
}

macro_rules! backend_suite {
    ($name:ident, $kind:expr) => {
        mod $name {
            use super::*;

            fn dev() -> Device {
                common::device($kind)
            }

            #[test]
            fn conv3x3_same_silu_odd_sizes_batch2() {
                check_conv(&dev(), conv_case(2, 5, 13, 11, 7, 3, 1, 1, 1, Activation::Silu), 1);
            }
            #[test]
            fn conv3x3_stride2_relu() {
                check_conv(&dev(), conv_case(1, 3, 17, 23, 16, 3, 2, 1, 1, Activation::Relu), 2);
            }
            #[test]
            fn conv1x1_pointwise_channels_not_multiple_of_4() {
                check_conv(&dev(), conv_case(3, 13, 9, 7, 10, 1, 1, 0, 1, Activation::None), 3);
            }
            #[test]
            fn conv1x1_pointwise_kernel_tails() {
                // planes of a multiple of 4 pixels take the pointwise kernel:
                // partial 16-pixel blocks (hw 20, 36), channels not a multiple of 8
                check_conv(&dev(), conv_case(3, 13, 4, 5, 10, 1, 1, 0, 1, Activation::Relu), 31);
                check_conv(&dev(), conv_case(2, 7, 6, 6, 21, 1, 1, 0, 1, Activation::LeakyRelu(0.1)), 32);
                check_conv(&dev(), conv_case(1, 1, 2, 2, 3, 1, 1, 0, 1, Activation::Sigmoid), 33);
                // OSNet x0.25 shapes (128x64 crops: 16x8 and 32x16 planes)
                check_conv(&dev(), conv_case(4, 32, 16, 8, 128, 1, 1, 0, 1, Activation::None), 34);
                check_conv(&dev(), conv_case(5, 64, 32, 16, 16, 1, 1, 0, 1, Activation::Relu), 35);
            }
            #[test]
            fn conv1x1_on_1x1_planes_fully_connected() {
                // OSNet's gates and final Gemm; output channels not a multiple of 4
                check_conv(&dev(), conv_case(16, 128, 1, 1, 512, 1, 1, 0, 1, Activation::None), 61);
                check_conv(&dev(), conv_case(5, 7, 1, 1, 10, 1, 1, 0, 1, Activation::Relu), 62);
                check_conv(&dev(), conv_case(3, 16, 1, 1, 1, 1, 1, 0, 1, Activation::Sigmoid), 63);
                check_conv(&dev(), conv_case(3, 260, 1, 1, 1, 1, 1, 0, 1, Activation::Tanh), 64);
            }
            #[test]
            fn conv1d_as_1xk_strided_rows_tanh() {
                // A Conv1d over laser beams: one row, a 1x5 kernel, stride 2 along it.
                let mut c = conv_case(2, 3, 1, 37, 8, 1, 1, 0, 1, Activation::Tanh);
                c.k = (1, 5);
                c.stride = (1, 2);
                check_conv(&dev(), c, 65);
            }
            #[test]
            fn conv_with_fused_residual() {
                // pointwise kernel epilogue (hw 20), and the lowered fallbacks:
                // a 1x1 on planes of 63 pixels, a padded 3x3
                check_conv_residual(&dev(), conv_case(3, 13, 4, 5, 10, 1, 1, 0, 1, Activation::Relu), 41);
                check_conv_residual(&dev(), conv_case(2, 24, 8, 8, 48, 1, 1, 0, 1, Activation::None), 42);
                check_conv_residual(&dev(), conv_case(2, 5, 9, 7, 6, 1, 1, 0, 1, Activation::Relu), 43);
                check_conv_residual(&dev(), conv_case(1, 4, 7, 6, 5, 3, 1, 1, 1, Activation::Silu), 44);
            }
            #[test]
            fn scale_add_gated_sum() {
                // planes of 7x5 (a partial quad) and 1x1, batch 3
                for (s, seed) in [(Shape::new(3, 5, 7, 5), 51), (Shape::new(2, 9, 1, 1), 52), (Shape::new(1, 16, 64, 32), 53)] {
                    let g = Shape::new(s.n, s.c, 1, 1);
                    let (x, gv, y) = (random(s.numel(), seed), random(g.numel(), seed + 1), random(s.numel(), seed + 2));
                    let want: Vec<f32> =
                        (0..s.numel()).map(|i| (x[i] as f64 * gv[i / s.hw()] as f64 + y[i] as f64) as f32).collect();
                    let (os, got) = run_op(&dev(), Op::ScaleAdd, &[(s, x), (g, gv), (s, y)]);
                    assert_eq!(os, s);
                    let err = rel_l2(&got, &want);
                    assert!(err < TOL, "scale_add {s} rel L2 {err:e}");
                }
            }
            #[test]
            fn conv5x5_leaky_relu_asymmetric_padding() {
                let mut c = conv_case(1, 4, 12, 10, 6, 5, 1, 2, 1, Activation::LeakyRelu(0.1));
                c.pad = (1, 2, 3, 0);
                check_conv(&dev(), c, 4);
            }
            #[test]
            fn conv_grouped_sigmoid() {
                check_conv(&dev(), conv_case(2, 12, 8, 9, 18, 3, 1, 1, 3, Activation::Sigmoid), 5);
            }
            #[test]
            fn conv_depthwise_stride2() {
                check_conv(&dev(), conv_case(2, 24, 15, 15, 24, 3, 2, 1, 24, Activation::None), 6);
            }
            #[test]
            fn conv_depthwise_dilated_asymmetric_padding_5x5() {
                let c = ConvCase { n: 2, ic: 6, h: 17, w: 21, oc: 6, k: (5, 5), stride: (1, 1), pad: (2, 4, 1, 0), dilation: (2, 1), groups: 6, act: Activation::Relu };
                check_conv(&dev(), c, 9);
                let c = ConvCase { n: 1, ic: 4, h: 9, w: 30, oc: 4, k: (3, 3), stride: (2, 3), pad: (1, 1, 1, 1), dilation: (1, 1), groups: 4, act: Activation::None };
                check_conv(&dev(), c, 10);
            }
            #[test]
            fn conv_depthwise_shufflenet_shapes_and_column_tails() {
                // FastestV2's blocks (batch 4, rows not a multiple of the
                // GPU kernel's 8-column tile), one without padding, one 1x1.
                check_conv(&dev(), conv_case(4, 48, 22, 22, 48, 3, 1, 1, 48, Activation::None), 11);
                check_conv(&dev(), conv_case(4, 96, 11, 11, 96, 3, 2, 1, 96, Activation::Relu), 12);
                check_conv(&dev(), conv_case(2, 8, 9, 17, 8, 3, 1, 0, 8, Activation::Silu), 13);
                check_conv(&dev(), conv_case(1, 5, 3, 9, 5, 1, 1, 0, 5, Activation::None), 14);
                // 5x5 stride 3: an input window wider than the kernel keeps in registers.
                check_conv(&dev(), conv_case(2, 6, 20, 41, 6, 5, 3, 2, 6, Activation::Relu), 15);
            }
            #[test]
            fn conv_dilated_rectangular_kernel() {
                let c = ConvCase { n: 1, ic: 3, h: 14, w: 19, oc: 5, k: (3, 2), stride: (1, 2), pad: (2, 1, 2, 1), dilation: (2, 1), groups: 1, act: Activation::None };
                check_conv(&dev(), c, 7);
            }
            #[test]
            fn conv_wide_deep_matches_yolo_layer_shape() {
                check_conv(&dev(), conv_case(1, 64, 20, 20, 128, 3, 2, 1, 1, Activation::Silu), 8);
            }

            #[test]
            fn maxpool_5x5_same_and_2x2_stride2() {
                let s = Shape::new(2, 3, 11, 9);
                let x = random(s.numel(), 10);
                for (k, st, p) in [(5, 1, 2), (2, 2, 0), (3, 2, 1)] {
                    let (_, got) = run_op(&dev(), Op::MaxPool { kernel: (k, k), stride: (st, st), padding: (p, p) }, &[(s, x.clone())]);
                    assert_eq!(got, sizes_ref_maxpool(&x, s, k, st, p), "k {k} s {st} p {p}");
                }
            }

            #[test]
            fn upsample_nearest_2x_and_3x1() {
                let s = Shape::new(2, 3, 5, 7);
                let x = random(s.numel(), 11);
                for (sh, sw) in [(2, 2), (3, 1)] {
                    let (os, got) = run_op(&dev(), Op::Upsample { scale_h: sh, scale_w: sw }, &[(s, x.clone())]);
                    for plane in 0..s.n * s.c {
                        for y in 0..os.h {
                            for xx in 0..os.w {
                                assert_eq!(got[plane * os.hw() + y * os.w + xx], x[plane * s.hw() + (y / sh) * s.w + xx / sw]);
                            }
                        }
                    }
                }
            }

            #[test]
            fn concat_then_slice_round_trips() {
                let a = (Shape::new(2, 3, 4, 5), random(120, 12));
                let b = (Shape::new(2, 5, 4, 5), random(200, 13));
                let (os, cat) = run_op(&dev(), Op::Concat, &[a.clone(), b.clone()]);
                assert_eq!(os, Shape::new(2, 8, 4, 5));
                let (_, back_a) = run_op(&dev(), Op::SliceChannels { start: 0, len: 3 }, &[(os, cat.clone())]);
                let (_, back_b) = run_op(&dev(), Op::SliceChannels { start: 3, len: 5 }, &[(os, cat)]);
                assert_eq!(back_a, a.1);
                assert_eq!(back_b, b.1);
            }

            #[test]
            fn channel_shuffle_matches_reshape_transpose() {
                let s = Shape::new(2, 6, 3, 5);
                let x = random(s.numel(), 14);
                let (_, got) = run_op(&dev(), Op::ChannelShuffle { groups: 2 }, &[(s, x.clone())]);
                // reshape (n, g, c/g, hw) -> transpose (n, c/g, g, hw)
                for n in 0..2 {
                    for g in 0..2 {
                        for i in 0..3 {
                            for p in 0..15 {
                                assert_eq!(got[(n * 6 + i * 2 + g) * 15 + p], x[(n * 6 + g * 3 + i) * 15 + p]);
                            }
                        }
                    }
                }
            }

            #[test]
            fn add_mul_sigmoid_elementwise() {
                let s = Shape::new(3, 7, 5, 3);
                let a = random(s.numel(), 15);
                let b = random(s.numel(), 16);
                let (_, sum) = run_op(&dev(), Op::Binary(BinaryOp::Add), &[(s, a.clone()), (s, b.clone())]);
                let (_, prod) = run_op(&dev(), Op::Binary(BinaryOp::Mul), &[(s, a.clone()), (s, b.clone())]);
                let (_, sig) = run_op(&dev(), Op::Activation(Activation::Sigmoid), &[(s, a.clone())]);
                let want_sum: Vec<f32> = a.iter().zip(&b).map(|(x, y)| x + y).collect();
                let want_prod: Vec<f32> = a.iter().zip(&b).map(|(x, y)| x * y).collect();
                let want_sig: Vec<f32> = a.iter().map(|&x| act64(Activation::Sigmoid, x as f64) as f32).collect();
                assert_eq!(sum, want_sum);
                assert_eq!(prod, want_prod);
                assert!(rel_l2(&sig, &want_sig) < TOL);
            }

            #[test]
            fn binary_ops_broadcast_like_numpy() {
                let sa = Shape::new(2, 5, 3, 7);
                let a = random(sa.numel(), 40);
                for (sb, seed) in [(Shape::new(2, 5, 1, 1), 41), (Shape::new(1, 5, 1, 1), 47), (Shape::new(1, 5, 3, 1), 42), (Shape::new(1, 1, 1, 7), 43), (sa, 44)] {
                    let b: Vec<f32> = random(sb.numel(), seed).iter().map(|v| v + 2.0).collect();
                    for op in [BinaryOp::Add, BinaryOp::Sub, BinaryOp::Mul, BinaryOp::Div] {
                        let (os, got) = run_op(&dev(), Op::Binary(op), &[(sa, a.clone()), (sb, b.clone())]);
                        assert_eq!(os, sa);
                        for n in 0..2 { for c in 0..5 { for h in 0..3 { for w in 0..7 {
                            let bi = ((n.min(sb.n - 1) * sb.c + c.min(sb.c - 1)) * sb.h + h.min(sb.h - 1)) * sb.w + w.min(sb.w - 1);
                            let want = op.apply(a[((n * 5 + c) * 3 + h) * 7 + w], b[bi]);
                            // GPU division may be 2.5 ulp off (WGSL's precision rule).
                            let g = got[((n * 5 + c) * 3 + h) * 7 + w];
                            assert!((g - want).abs() <= 1e-6 * want.abs().max(1.0), "{op:?} {sb}: {g} vs {want}");
                        }}}}
                    }
                }
            }

            #[test]
            fn binary_over_more_planes_than_one_dispatch_row() {
                // 4.2 M (n, c) planes of 3 pixels: one invocation each, more than
                // 65535 workgroups, so the GPU dispatch spills into y.
                let (sa, sb) = (Shape::new(2, 2_100_000, 1, 3), Shape::new(1, 2_100_000, 1, 1));
                let (a, b) = (random(sa.numel(), 48), random(sb.numel(), 49));
                let (_, got) = run_op(&dev(), Op::Binary(BinaryOp::Mul), &[(sa, a.clone()), (sb, b.clone())]);
                let want: Vec<f32> = (0..sa.numel()).map(|i| a[i] * b[(i / 3) % 2_100_000]).collect();
                assert_eq!(got, want);
            }

            #[test]
            fn avgpool_and_global_avgpool() {
                let s = Shape::new(2, 3, 9, 8);
                let x = random(s.numel(), 45);
                for (k, st, p, include) in [(2, 2, 0, true), (3, 2, 1, true), (3, 1, 1, false)] {
                    let op = Op::AvgPool { kernel: (k, k), stride: (st, st), padding: (p, p), count_include_pad: include };
                    let (os, got) = run_op(&dev(), op, &[(s, x.clone())]);
                    let mut want = Vec::new();
                    for plane in 0..s.n * s.c { for oy in 0..os.h { for ox in 0..os.w {
                        let (mut sum, mut cnt) = (0.0f64, 0);
                        for ky in 0..k { for kx in 0..k {
                            let (iy, ix) = ((oy * st + ky) as isize - p as isize, (ox * st + kx) as isize - p as isize);
                            if iy >= 0 && ix >= 0 && (iy as usize) < s.h && (ix as usize) < s.w {
                                sum += x[plane * s.hw() + iy as usize * s.w + ix as usize] as f64;
                                cnt += 1;
                            }
                        }}
                        want.push((sum / if include { (k * k) as f64 } else { cnt as f64 }) as f32);
                    }}}
                    assert!(rel_l2(&got, &want) < TOL, "k {k} s {st} p {p}");
                }
                let (os, got) = run_op(&dev(), Op::GlobalAvgPool, &[(s, x.clone())]);
                assert_eq!(os, Shape::new(2, 3, 1, 1));
                let want: Vec<f32> = (0..6).map(|pl| (x[pl * 72..(pl + 1) * 72].iter().map(|v| *v as f64).sum::<f64>() / 72.0) as f32).collect();
                assert!(rel_l2(&got, &want) < TOL);
            }

            #[test]
            fn permute_of_five_axes_and_reshape_alias() {
                let dims = vec![2, 3, 4, 5, 6];
                let perm = vec![1, 0, 4, 2, 3];
                let n: usize = dims.iter().product();
                let x = random(n, 46);
                let s = Shape::new(6, 4, 5, 6);
                let mut g = Graph::new();
                let xi = g.input(s);
                // reshape is an alias; the permute reads through it
                let r = g.push(Op::Reshape { shape: Shape::new(1, 1, 1, n) }, &[xi], "reshape").unwrap();
                let y = g.push(Op::Permute { dims: dims.clone(), perm: perm.clone(), shape: Shape::new(3, 2, 6, 20) }, &[r], "permute").unwrap();
                let z = g.push(Op::Reshape { shape: Shape::new(1, 1, 1, n) }, &[y], "flat").unwrap();
                g.mark_output(z);
                let got = dev().compile(&g).unwrap().run(&[bytemuck::cast_slice(&x)]).unwrap().remove(0);
                let st = [360, 120, 30, 6, 1];
                let mut k = 0;
                for a in 0..3 { for b in 0..2 { for c in 0..6 { for d in 0..4 { for e in 0..5 {
                    // output axes (1, 0, 4, 2, 3) of input [2,3,4,5,6]
                    assert_eq!(got[k], x[b * st[0] + a * st[1] + d * st[2] + e * st[3] + c * st[4]]);
                    k += 1;
                }}}}}
            }

            #[test]
            fn permute_with_odd_sizes_and_shufflenet_pattern() {
                // Totals not a multiple of the GPU kernel's 8-element run, and
                // runs that carry across several axes.
                for (dims, perm) in [(vec![3, 5, 7], vec![2, 0, 1]), (vec![24, 2, 11], vec![1, 0, 2]), (vec![1, 1, 13], vec![2, 1, 0])] {
                    let n: usize = dims.iter().product();
                    let x = random(n, 50);
                    let mut g = Graph::new();
                    let xi = g.input(Shape::new(1, 1, 1, n));
                    let out_dims: Vec<usize> = perm.iter().map(|&a| dims[a]).collect();
                    let y = g.push(Op::Permute { dims: dims.clone(), perm: perm.clone(), shape: Shape::new(1, 1, 1, n) }, &[xi], "permute").unwrap();
                    g.mark_output(y);
                    let got = dev().compile(&g).unwrap().run(&[bytemuck::cast_slice(&x)]).unwrap().remove(0);
                    let in_st = [dims[1] * dims[2], dims[2], 1];
                    let mut k = 0;
                    for a in 0..out_dims[0] { for b in 0..out_dims[1] { for c in 0..out_dims[2] {
                        let mut src = 0;
                        for (o, v) in [a, b, c].into_iter().enumerate() {
                            src += v * in_st[perm[o]];
                        }
                        assert_eq!(got[k], x[src], "{dims:?} {perm:?} at {k}");
                        k += 1;
                    }}}
                }
            }

            #[test]
            fn softmax_over_channels() {
                let s = Shape::new(2, 17, 3, 5);
                let x: Vec<f32> = random(s.numel(), 17).iter().map(|v| v * 20.0).collect();
                let (_, got) = run_op(&dev(), Op::SoftmaxChannels, &[(s, x.clone())]);
                let mut want = vec![0.0f32; x.len()];
                for n in 0..2 {
                    for p in 0..15 {
                        let idx = |c: usize| (n * 17 + c) * 15 + p;
                        let m = (0..17).map(|c| x[idx(c)] as f64).fold(f64::MIN, f64::max);
                        let sum: f64 = (0..17).map(|c| (x[idx(c)] as f64 - m).exp()).sum();
                        for c in 0..17 {
                            want[idx(c)] = ((x[idx(c)] as f64 - m).exp() / sum) as f32;
                        }
                    }
                }
                assert!(rel_l2(&got, &want) < TOL, "{}", rel_l2(&got, &want));
            }

            #[test]
            fn letterbox_of_two_differently_sized_images() {
                let sizes = [ImageSize { width: 37, height: 20 }, ImageSize { width: 16, height: 29 }];
                let mut rgba = Vec::new();
                for (i, s) in sizes.iter().enumerate() {
                    for y in 0..s.height {
                        for x in 0..s.width {
                            rgba.extend([(x * 7 + i * 40) as u8, (y * 9) as u8, ((x * y) % 251) as u8, 255]);
                        }
                    }
                }
                let packed: Vec<f32> = bytemuck::pod_collect_to_vec(&rgba);
                let op = Op::Letterbox { images: sizes.to_vec(), size: 32, pad_value: 114.0 / 255.0, stretch: false };
                let (os, got) = run_op(&dev(), op, &[(Shape::new(1, 1, 1, packed.len()), packed)]);
                assert_eq!(os, Shape::new(2, 3, 32, 32));
                let want = letterbox_ref(&rgba, &sizes, 32);
                // Identical up to a rounding flip of one 8-bit level.
                let worst = common::max_abs(&got, &want);
                assert!(worst <= 1.0 / 255.0 + 1e-6, "max diff {worst}");
                let exact = got.iter().zip(&want).filter(|(a, b)| a == b).count();
                assert!(exact as f64 >= 0.99 * got.len() as f64, "{exact} of {} exact", got.len());
            }

            #[test]
            fn crop_resize_of_boxes_across_two_images() {
                let sizes = [ImageSize { width: 41, height: 30 }, ImageSize { width: 23, height: 52 }];
                let mut rgba = Vec::new();
                for (i, s) in sizes.iter().enumerate() {
                    for y in 0..s.height {
                        for x in 0..s.width {
                            rgba.extend([(x * 5 + i * 70) as u8, (y * 4) as u8, ((x * y + 7) % 253) as u8, 255]);
                        }
                    }
                }
                // image, x1, y1, x2, y2, valid: a downscale, an upscale with a
                // fractional box, and one padding row.
                let boxes: Vec<f32> = [
                    [0.0, 2.0, 1.0, 39.0, 29.0, 1.0, 0.0, 0.0],
                    [1.0, 3.5, 10.25, 9.5, 22.0, 1.0, 0.0, 0.0],
                    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                ]
                .concat();
                let (mean, std) = ([0.485, 0.456, 0.406], [0.229, 0.224, 0.225]);
                let packed: Vec<f32> = bytemuck::pod_collect_to_vec(&rgba);
                let op = Op::CropResize { images: sizes.to_vec(), max_boxes: 3, out_h: 16, out_w: 8, mean, std };
                let (os, got) = run_op(&dev(), op, &[(Shape::new(1, 1, 1, packed.len()), packed), (Shape::new(1, 1, 1, 24), boxes.clone())]);
                assert_eq!(os, Shape::new(3, 3, 16, 8));
                let want = crop_ref(&rgba, &sizes, &boxes, 16, 8, mean, std);
                // Within one 8-bit rounding flip (1/255/std in normalised units).
                let worst = common::max_abs(&got, &want);
                assert!(worst <= 1.0 / 255.0 / 0.224 + 1e-4, "max diff {worst}");
                assert!(got[2 * 3 * 128..].iter().all(|v| *v == 0.0), "padding row is zeros");
            }

            #[test]
            fn yolov8_decode_matches_dfl_reference() {
                let (reg, nc) = (16, 3);
                let levels = [Shape::new(2, 4 * reg + nc, 4, 4), Shape::new(2, 4 * reg + nc, 2, 2)];
                let data: Vec<Vec<f32>> = levels.iter().enumerate().map(|(i, s)| random(s.numel(), 20 + i as u64).iter().map(|v| v * 4.0).collect()).collect();
                // A perturbed projection, as quantised checkpoints carry.
                let dfl: Vec<f32> = (0..reg).map(|i| i as f32 * 0.97 + 0.01 * (i % 3) as f32).collect();
                let op = Op::Yolov8Decode { strides: vec![8, 16], reg_max: reg, num_classes: nc, dfl: Arc::new(dfl.clone()) };
                let (os, got) = run_op(&dev(), op, &[(levels[0], data[0].clone()), (levels[1], data[1].clone())]);
                assert_eq!(os, Shape::new(2, 4 + nc, 1, 20));
                let want = decode_ref(&data, &levels, &[8, 16], reg, nc, &dfl);
                assert!(rel_l2(&got, &want) < TOL, "{}", rel_l2(&got, &want));
            }
        }
    };
}

backend_suite!(gpu, BackendKind::Gpu);
backend_suite!(cpu, BackendKind::Cpu);

/// Pillow's antialiased bilinear letterbox written from its definition, in f64.
fn letterbox_ref(rgba: &[u8], sizes: &[ImageSize], size: usize) -> Vec<f32> {
    let taps = |d: usize, src: usize, dst: usize| -> (usize, Vec<f64>) {
        let scale = src as f64 / dst as f64;
        let fs = scale.max(1.0);
        let center = (d as f64 + 0.5) * scale;
        let lo = ((center - fs + 0.5).floor().max(0.0) as usize).min(src - 1);
        let hi = ((center + fs + 0.5).floor() as usize).clamp(lo + 1, src);
        let w: Vec<f64> = (lo..hi).map(|i| (1.0 - ((i as f64 - center + 0.5) / fs).abs()).max(0.0)).collect();
        let sum: f64 = w.iter().sum();
        (lo, w.iter().map(|v| v / sum).collect())
    };
    let mut out = vec![114.0f32 / 255.0; sizes.len() * 3 * size * size];
    let mut off = 0;
    for (i, s) in sizes.iter().enumerate() {
        let p = LetterboxPlacement::compute(*s, size);
        for y in 0..p.new_height {
            for x in 0..p.new_width {
                let (x0, wx) = taps(x, s.width, p.new_width);
                let (y0, wy) = taps(y, s.height, p.new_height);
                for ch in 0..3 {
                    let mut acc = 0.0;
                    for (j, wj) in wy.iter().enumerate() {
                        let h: f64 = wx.iter().enumerate().map(|(k, wk)| wk * rgba[(off + (y0 + j) * s.width + x0 + k) * 4 + ch] as f64).sum();
                        acc += wj * (h + 0.5).floor().clamp(0.0, 255.0);
                    }
                    out[((i * 3 + ch) * size + y + p.pad_y) * size + x + p.pad_x] = ((acc + 0.5).floor().clamp(0.0, 255.0) / 255.0) as f32;
                }
            }
        }
        off += s.width * s.height;
    }
    out
}

/// Pillow's bilinear over a box region, written from its definition in f64.
fn crop_ref(rgba: &[u8], sizes: &[ImageSize], boxes: &[f32], oh: usize, ow: usize, mean: [f32; 3], std: [f32; 3]) -> Vec<f32> {
    let taps = |d: usize, src: usize, start: f64, extent: f64, dst: usize| -> (usize, Vec<f64>) {
        let scale = extent / dst as f64;
        let fs = scale.max(1.0);
        let center = start + (d as f64 + 0.5) * scale;
        let lo = ((center - fs + 0.5).floor().max(0.0) as usize).min(src - 1);
        let hi = ((center + fs + 0.5).floor().max(0.0) as usize).clamp(lo + 1, src);
        let w: Vec<f64> = (lo..hi).map(|i| (1.0 - ((i as f64 - center + 0.5) / fs).abs()).max(0.0)).collect();
        let sum: f64 = w.iter().sum();
        (lo, w.iter().map(|v| v / sum).collect())
    };
    let n = boxes.len() / 8;
    let mut out = vec![0.0f32; n * 3 * oh * ow];
    for b in 0..n {
        let r = &boxes[b * 8..b * 8 + 8];
        if r[5] == 0.0 {
            continue;
        }
        let ii = r[0] as usize;
        let off: usize = sizes[..ii].iter().map(|s| s.width * s.height).sum();
        let s = sizes[ii];
        for y in 0..oh {
            for x in 0..ow {
                let (x0, wx) = taps(x, s.width, r[1] as f64, (r[3] - r[1]) as f64, ow);
                let (y0, wy) = taps(y, s.height, r[2] as f64, (r[4] - r[2]) as f64, oh);
                for ch in 0..3 {
                    let mut acc = 0.0;
                    for (j, wj) in wy.iter().enumerate() {
                        let h: f64 = wx.iter().enumerate().map(|(k, wk)| wk * rgba[(off + (y0 + j) * s.width + x0 + k) * 4 + ch] as f64).sum();
                        acc += wj * (h + 0.5).floor().clamp(0.0, 255.0);
                    }
                    let v = (acc + 0.5).floor().clamp(0.0, 255.0) / 255.0;
                    out[((b * 3 + ch) * oh + y) * ow + x] = ((v - mean[ch] as f64) / std[ch] as f64) as f32;
                }
            }
        }
    }
    out
}

fn decode_ref(data: &[Vec<f32>], levels: &[Shape], strides: &[usize], reg: usize, nc: usize, dfl: &[f32]) -> Vec<f32> {
    let anchors: usize = levels.iter().map(|s| s.hw()).sum();
    let n = levels[0].n;
    let mut out = vec![0.0f32; n * (4 + nc) * anchors];
    for b in 0..n {
        let mut a0 = 0;
        for (l, s) in levels.iter().enumerate() {
            for p in 0..s.hw() {
                let v = |c: usize| data[l][(b * s.c + c) * s.hw() + p] as f64;
                let mut d = [0.0f64; 4];
                for (side, dv) in d.iter_mut().enumerate() {
                    let m = (0..reg).map(|k| v(side * reg + k)).fold(f64::MIN, f64::max);
                    let z: f64 = (0..reg).map(|k| (v(side * reg + k) - m).exp()).sum();
                    *dv = (0..reg).map(|k| dfl[k] as f64 * (v(side * reg + k) - m).exp()).sum::<f64>() / z;
                }
                let (ax, ay) = ((p % s.w) as f64 + 0.5, (p / s.w) as f64 + 0.5);
                let st = strides[l] as f64;
                let row = |r: usize| (b * (4 + nc) + r) * anchors + a0 + p;
                out[row(0)] = ((ax + (d[2] - d[0]) / 2.0) * st) as f32;
                out[row(1)] = ((ay + (d[3] - d[1]) / 2.0) * st) as f32;
                out[row(2)] = ((d[0] + d[2]) * st) as f32;
                out[row(3)] = ((d[1] + d[3]) * st) as f32;
                for k in 0..nc {
                    out[row(4 + k)] = (1.0 / (1.0 + (-v(4 * reg + k)).exp())) as f32;
                }
            }
            a0 += s.hw();
        }
    }
    out
}

/// The WGSL GEMM (the benchmarks' ceiling) against the CPU SGEMM.
#[test]
fn gpu_gemm_matches_cpu_sgemm() {
    let Device::Gpu(ctx) = common::device(BackendKind::Gpu) else { panic!("GPU backend expected") };
    let (m, n, k) = (24, 48, 37);
    let a = random(m * k, 30);
    let b = random(k * n, 31);
    let got = sheepdog_engine::gpu::gemm::GpuGemm::new(ctx, &a, &b, m, n, k).expect("gemm").run().expect("run");
    let mut want = vec![0.0f32; m * n];
    sheepdog_engine::cpu::ops::sgemm_parallel(&a, &b, &mut want, m, k, n);
    assert!(rel_l2(&got, &want) < TOL, "{}", rel_l2(&got, &want));
    // and the CPU SGEMM against the definition
    for (i, j) in [(0, 0), (5, 17), (23, 47)] {
        let dot: f64 = (0..k).map(|kk| a[i * k + kk] as f64 * b[kk * n + j] as f64).sum();
        assert!((want[i * n + j] as f64 - dot).abs() < 1e-5, "({i},{j})");
    }
}
