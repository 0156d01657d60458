//! YOLOv8 (Ultralytics `yolov8.yaml`), any of n/s/m/l/x: channel widths and
//! block depths are read from the tensor shapes, nothing is hard-coded.

use std::sync::Arc;

use crate::error::{EngineError, Result};
use crate::graph::{Activation, BatchNorm, BinaryOp, Conv2d, Graph, Op, ValueId};
use crate::weights::VarBuilder;

/// Ultralytics' BatchNorm2d epsilon.
const BN_EPS: f32 = 1e-3;

/// Conv + BN (if the checkpoint is unfused) + SiLU, recorded as three ops
/// that the rewrite pass folds and fuses into one convolution.
pub struct ConvBlock {
    conv: Conv2d,
    bn: Option<BatchNorm>,
    activation: Activation,
    label: String,
}

impl ConvBlock {
    pub fn load(vb: &VarBuilder, stride: usize) -> Result<Self> {
        let parts = vb.conv_bn(BN_EPS)?;
        let mut block = Self::from_parts(vb, parts.weight.shape.clone(), parts.weight.data, parts.bias, stride, Activation::Silu);
        block.bn = parts.bn;
        Ok(block)
    }

    /// A plain `nn.Conv2d` with bias and no activation (the Detect head's last convs).
    pub fn load_plain(vb: &VarBuilder) -> Result<Self> {
        let w = vb.get("weight", &[None, None, None, None])?;
        let b = vb.get("bias", &[Some(w.shape[0])])?;
        Ok(Self::from_parts(vb, w.shape.clone(), w.data, Some(b.data), 1, Activation::None))
    }

    fn from_parts(vb: &VarBuilder, shape: Vec<usize>, w: Arc<Vec<f32>>, b: Option<Arc<Vec<f32>>>, stride: usize, activation: Activation) -> Self {
        let (kh, kw) = (shape[2], shape[3]);
        let conv = Conv2d {
            weight: w,
            bias: b,
            out_channels: shape[0],
            kernel: (kh, kw),
            stride: (stride, stride),
            padding: (kh / 2, kw / 2, kh / 2, kw / 2),
            dilation: (1, 1),
            groups: 1,
            activation: Activation::None,
        };
        Self { conv, bn: None, activation, label: vb.prefix().to_string() }
    }

    pub fn out_channels(&self) -> usize {
        self.conv.out_channels
    }

    pub fn forward(&self, g: &mut Graph, x: ValueId) -> Result<ValueId> {
        let mut y = g.push(Op::Conv2d(self.conv.clone()), &[x], self.label.clone())?;
        if let Some(bn) = &self.bn {
            y = g.push(Op::BatchNorm(bn.clone()), &[y], format!("{}.bn", self.label))?;
        }
        if self.activation != Activation::None {
            y = g.push(Op::Activation(self.activation), &[y], format!("{}.act", self.label))?;
        }
        Ok(y)
    }
}

/// Two 3x3 convs, with a residual when the block is a shortcut one.
pub struct Bottleneck {
    cv1: ConvBlock,
    cv2: ConvBlock,
    shortcut: bool,
}

impl Bottleneck {
    pub fn load(vb: &VarBuilder, shortcut: bool) -> Result<Self> {
        Ok(Self { cv1: ConvBlock::load(&vb.pp("cv1"), 1)?, cv2: ConvBlock::load(&vb.pp("cv2"), 1)?, shortcut })
    }

    pub fn forward(&self, g: &mut Graph, x: ValueId) -> Result<ValueId> {
        let y = self.cv1.forward(g, x)?;
        let y = self.cv2.forward(g, y)?;
        if self.shortcut && g.shape(x) == g.shape(y) {
            g.push(Op::Binary(BinaryOp::Add), &[x, y], format!("{}.add", self.cv2.label))
        } else {
            Ok(y)
        }
    }
}

/// CSP bottleneck with two convolutions: split cv1's output in halves, run
/// the bottlenecks on the second half, concatenate every intermediate, cv2.
pub struct C2f {
    cv1: ConvBlock,
    cv2: ConvBlock,
    m: Vec<Bottleneck>,
    label: String,
}

impl C2f {
    pub fn load(vb: &VarBuilder, shortcut: bool) -> Result<Self> {
        let mut m = Vec::new();
        while vb.pp("m").pp(m.len()).contains("cv1.conv.weight") {
            m.push(Bottleneck::load(&vb.pp("m").pp(m.len()), shortcut)?);
        }
        if m.is_empty() {
            return Err(EngineError::MissingTensor { path: vb.path().to_path_buf(), name: format!("{}.m.0.cv1.conv.weight", vb.prefix()) });
        }
        Ok(Self { cv1: ConvBlock::load(&vb.pp("cv1"), 1)?, cv2: ConvBlock::load(&vb.pp("cv2"), 1)?, m, label: vb.prefix().to_string() })
    }

    pub fn forward(&self, g: &mut Graph, x: ValueId) -> Result<ValueId> {
        let y = self.cv1.forward(g, x)?;
        let half = self.cv1.out_channels() / 2;
        let a = g.push(Op::SliceChannels { start: 0, len: half }, &[y], format!("{}.split0", self.label))?;
        let mut last = g.push(Op::SliceChannels { start: half, len: half }, &[y], format!("{}.split1", self.label))?;
        let mut parts = vec![a, last];
        for b in &self.m {
            last = b.forward(g, last)?;
            parts.push(last);
        }
        let cat = g.push(Op::Concat, &parts, format!("{}.cat", self.label))?;
        self.cv2.forward(g, cat)
    }
}

/// Spatial pyramid pooling, fast: three chained 5x5 max pools.
pub struct Sppf {
    cv1: ConvBlock,
    cv2: ConvBlock,
    label: String,
}

impl Sppf {
    pub fn load(vb: &VarBuilder) -> Result<Self> {
        Ok(Self { cv1: ConvBlock::load(&vb.pp("cv1"), 1)?, cv2: ConvBlock::load(&vb.pp("cv2"), 1)?, label: vb.prefix().to_string() })
    }

    pub fn forward(&self, g: &mut Graph, x: ValueId) -> Result<ValueId> {
        let x = self.cv1.forward(g, x)?;
        let mut parts = vec![x];
        for i in 0..3 {
            let last = *parts.last().unwrap_or(&x);
            let pooled = g.push(Op::MaxPool { kernel: (5, 5), stride: (1, 1), padding: (2, 2) }, &[last], format!("{}.m{i}", self.label))?;
            parts.push(pooled);
        }
        let cat = g.push(Op::Concat, &parts, format!("{}.cat", self.label))?;
        self.cv2.forward(g, cat)
    }
}

/// The Detect head: per level a box branch (cv2) and a class branch (cv3),
/// then DFL decode to `[N, 4 + nc, anchors]`.
pub struct Detect {
    box_branch: Vec<[ConvBlock; 3]>,
    cls_branch: Vec<[ConvBlock; 3]>,
    pub reg_max: usize,
    pub num_classes: usize,
    dfl: Arc<Vec<f32>>,
    label: String,
}

impl Detect {
    pub fn load(vb: &VarBuilder, levels: usize) -> Result<Self> {
        let branch = |name: &str, i: usize| -> Result<[ConvBlock; 3]> {
            let b = vb.pp(name).pp(i);
            Ok([ConvBlock::load(&b.pp(0), 1)?, ConvBlock::load(&b.pp(1), 1)?, ConvBlock::load_plain(&b.pp(2))?])
        };
        let box_branch = (0..levels).map(|i| branch("cv2", i)).collect::<Result<Vec<_>>>()?;
        let cls_branch = (0..levels).map(|i| branch("cv3", i)).collect::<Result<Vec<_>>>()?;
        let reg_max = box_branch[0][2].out_channels() / 4;
        let num_classes = cls_branch[0][2].out_channels();
        // The DFL "conv" is nominally the projection 0..reg_max-1; quantised
        // exports perturb it (this checkpoint: 0.945, 2.008, ...), so the
        // decode uses the stored values rather than assuming them.
        let dfl = vb.pp("dfl.conv").get("weight", &[Some(1), Some(reg_max), Some(1), Some(1)])?.data;
        Ok(Self { box_branch, cls_branch, reg_max, num_classes, dfl, label: vb.prefix().to_string() })
    }

    pub fn forward(&self, g: &mut Graph, features: &[ValueId], strides: &[usize]) -> Result<ValueId> {
        let mut levels = Vec::new();
        for (i, &f) in features.iter().enumerate() {
            let mut b = f;
            for conv in &self.box_branch[i] {
                b = conv.forward(g, b)?;
            }
            let mut c = f;
            for conv in &self.cls_branch[i] {
                c = conv.forward(g, c)?;
            }
            levels.push(g.push(Op::Concat, &[b, c], format!("{}.cat{i}", self.label))?);
        }
        let op = Op::Yolov8Decode { strides: strides.to_vec(), reg_max: self.reg_max, num_classes: self.num_classes, dfl: self.dfl.clone() };
        g.push(op, &levels, format!("{}.decode", self.label))
    }
}

/// The whole network: backbone, PAN neck and Detect head.
pub struct YoloV8 {
    backbone_convs: [ConvBlock; 5],
    backbone_c2f: [C2f; 4],
    sppf: Sppf,
    neck_c2f: [C2f; 4],
    neck_convs: [ConvBlock; 2],
    pub detect: Detect,
}

impl YoloV8 {
    pub const STRIDES: [usize; 3] = [8, 16, 32];

    pub fn load(vb: &VarBuilder) -> Result<Self> {
        let m = vb.pp("model");
        let conv = |i: usize| ConvBlock::load(&m.pp(i), 2);
        Ok(Self {
            backbone_convs: [conv(0)?, conv(1)?, conv(3)?, conv(5)?, conv(7)?],
            backbone_c2f: [C2f::load(&m.pp(2), true)?, C2f::load(&m.pp(4), true)?, C2f::load(&m.pp(6), true)?, C2f::load(&m.pp(8), true)?],
            sppf: Sppf::load(&m.pp(9))?,
            neck_c2f: [C2f::load(&m.pp(12), false)?, C2f::load(&m.pp(15), false)?, C2f::load(&m.pp(18), false)?, C2f::load(&m.pp(21), false)?],
            neck_convs: [conv(16)?, conv(19)?],
            detect: Detect::load(&m.pp(22), 3)?,
        })
    }

    /// Records the network on `x` (`[N, 3, S, S]`, S a multiple of 32);
    /// returns the decoded `[N, 4 + nc, 1, anchors]`.
    pub fn forward(&self, g: &mut Graph, x: ValueId) -> Result<ValueId> {
        let s = g.shape(x);
        if s.c != 3 || !s.h.is_multiple_of(32) || !s.w.is_multiple_of(32) || s.h == 0 || s.w == 0 {
            return Err(EngineError::Input(format!("YOLOv8 needs a 3-channel input with sides that are multiples of 32, got {s}")));
        }
        let [c0, c1, c3, c5, c7] = &self.backbone_convs;
        let [b2, b4, b6, b8] = &self.backbone_c2f;
        let x = c0.forward(g, x)?;
        let x = c1.forward(g, x)?;
        let x = b2.forward(g, x)?;
        let x = c3.forward(g, x)?;
        let p3 = b4.forward(g, x)?;
        let x = c5.forward(g, p3)?;
        let p4 = b6.forward(g, x)?;
        let x = c7.forward(g, p4)?;
        let x = b8.forward(g, x)?;
        let p5 = self.sppf.forward(g, x)?;

        let [h12, h15, h18, h21] = &self.neck_c2f;
        let [c16, c19] = &self.neck_convs;
        let up = g.push(Op::Upsample { scale_h: 2, scale_w: 2 }, &[p5], "model.10")?;
        let cat = g.push(Op::Concat, &[up, p4], "model.11")?;
        let n12 = h12.forward(g, cat)?;
        let up = g.push(Op::Upsample { scale_h: 2, scale_w: 2 }, &[n12], "model.13")?;
        let cat = g.push(Op::Concat, &[up, p3], "model.14")?;
        let out3 = h15.forward(g, cat)?;
        let down = c16.forward(g, out3)?;
        let cat = g.push(Op::Concat, &[down, n12], "model.17")?;
        let out4 = h18.forward(g, cat)?;
        let down = c19.forward(g, out4)?;
        let cat = g.push(Op::Concat, &[down, p5], "model.20")?;
        let out5 = h21.forward(g, cat)?;
        self.detect.forward(g, &[out3, out4, out5], &Self::STRIDES)
    }
}
