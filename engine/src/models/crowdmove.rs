//! The CrowdMove collision-avoidance policy (Long et al. 2018) for
//! inference: three stacked 512-beam scans -> Conv1d(32, k5, s2) -> ReLU ->
//! Conv1d(32, k3, s2) -> ReLU -> FC 256 -> ReLU, joined with the polar goal
//! and the velocity -> FC 128 -> ReLU -> forward speed (sigmoid) and yaw
//! rate (tanh). Conv1d runs as a 1xk Conv2d over a one-row plane, the fully
//! connected layers as 1x1 convolutions over `[N, C, 1, 1]`. The tensor
//! names are those the training side (`sheepdog-crowdmove`) saves.

use std::sync::Arc;

use crate::error::{EngineError, Result};
use crate::graph::{Activation, Conv2d, Graph, Op, Shape, ValueId};
use crate::weights::VarBuilder;

/// A Conv1d (`[oc, ic, k]` weights) or a Linear (`[out, in]`) as a Conv2d.
pub struct Layer {
    conv: Conv2d,
    label: String,
}

impl Layer {
    /// `nn.Conv1d` with bias, no padding.
    pub fn conv1d(vb: &VarBuilder, stride: usize, activation: Activation) -> Result<Self> {
        let w = vb.get("weight", &[None, None, None])?;
        let b = vb.get("bias", &[Some(w.shape[0])])?;
        Ok(Self::new(vb, w.data, b.data, w.shape[0], (1, w.shape[2]), (1, stride), activation))
    }

    /// `nn.Linear` with bias.
    pub fn linear(vb: &VarBuilder, in_features: usize, activation: Activation) -> Result<Self> {
        let w = vb.get("weight", &[None, Some(in_features)])?;
        let b = vb.get("bias", &[Some(w.shape[0])])?;
        Ok(Self::new(vb, w.data, b.data, w.shape[0], (1, 1), (1, 1), activation))
    }

    fn new(vb: &VarBuilder, weight: Arc<Vec<f32>>, bias: Arc<Vec<f32>>, out_channels: usize, kernel: (usize, usize), stride: (usize, usize), activation: Activation) -> Self {
        let conv = Conv2d { weight, bias: Some(bias), out_channels, kernel, stride, padding: (0, 0, 0, 0), dilation: (1, 1), groups: 1, activation };
        Self { conv, label: vb.prefix().to_string() }
    }

    pub fn out_channels(&self) -> usize {
        self.conv.out_channels
    }

    pub fn forward(&self, g: &mut Graph, x: ValueId) -> Result<ValueId> {
        g.push(Op::Conv2d(self.conv.clone()), &[x], self.label.clone())
    }
}

/// The policy's layers as loaded.
pub struct CrowdMove {
    conv1: Layer,
    conv2: Layer,
    fc1: Layer,
    fc2: Layer,
    actor_v: Layer,
    actor_w: Layer,
    pub beams: usize,
    pub stack: usize,
    pub aux: usize,
}

impl CrowdMove {
    pub const BEAMS: usize = 512;
    pub const STACK: usize = 3;
    pub const AUX: usize = 4;

    pub fn load(vb: &VarBuilder) -> Result<Self> {
        let conv1 = Layer::conv1d(&vb.pp("conv1"), 2, Activation::Relu)?;
        let conv2 = Layer::conv1d(&vb.pp("conv2"), 2, Activation::Relu)?;
        let len1 = (Self::BEAMS - conv1.conv.kernel.1) / 2 + 1;
        let len2 = (len1 - conv2.conv.kernel.1) / 2 + 1;
        let fc1 = Layer::linear(&vb.pp("fc1"), conv2.out_channels() * len2, Activation::Relu)?;
        let fc2 = Layer::linear(&vb.pp("fc2"), fc1.out_channels() + Self::AUX, Activation::Relu)?;
        let actor_v = Layer::linear(&vb.pp("actor_v"), fc2.out_channels(), Activation::Sigmoid)?;
        let actor_w = Layer::linear(&vb.pp("actor_w"), fc2.out_channels(), Activation::Tanh)?;
        if actor_v.out_channels() != 1 || actor_w.out_channels() != 1 {
            return Err(EngineError::Weights { path: vb.path().to_path_buf(), reason: "action heads must have one output each".into() });
        }
        Ok(Self { conv1, conv2, fc1, fc2, actor_v, actor_w, beams: Self::BEAMS, stack: Self::STACK, aux: Self::AUX })
    }

    /// Records the network for a batch of `n` robots. Inputs: the scans
    /// `[n, 3, 1, 512]` (normalised, oldest first) and `[n, 4, 1, 1]`
    /// (goal distance m, goal bearing rad, forward speed m/s, yaw rate
    /// rad/s); output `[n, 2, 1, 1]`: mean forward speed and yaw rate.
    pub fn build(&self, n: usize) -> Result<Graph> {
        let mut g = Graph::new();
        let scans = g.input(Shape::new(n, self.stack, 1, self.beams));
        let aux = g.input(Shape::new(n, self.aux, 1, 1));
        let x = self.conv1.forward(&mut g, scans)?;
        let x = self.conv2.forward(&mut g, x)?;
        let s = g.shape(x);
        let x = g.push(Op::Reshape { shape: Shape::new(n, s.c * s.w, 1, 1) }, &[x], "flatten")?;
        let x = self.fc1.forward(&mut g, x)?;
        let x = g.push(Op::Concat, &[x, aux], "join")?;
        let h = self.fc2.forward(&mut g, x)?;
        let v = self.actor_v.forward(&mut g, h)?;
        let w = self.actor_w.forward(&mut g, h)?;
        let out = g.push(Op::Concat, &[v, w], "action")?;
        g.mark_output(out);
        Ok(g)
    }
}
