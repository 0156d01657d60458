//! The CrowdMove policy network in candle (training side), in the
//! published shape: three stacked 512-beam scans -> Conv1d(32, k5, s2) ->
//! Conv1d(32, k3, s2) -> FC 256, joined with the polar goal and the
//! velocity (4) -> FC 128 -> mean forward speed (sigmoid, m/s) and yaw rate
//! (tanh, rad/s), a learned log standard deviation, and a value head on
//! the same 128 features. Tensor names are the ones the engine's model
//! (`sheepdog_engine::models::crowdmove`) loads.
//!
//! Weights are initialised from the run's own generator (PyTorch's
//! default uniform bounds), so a seed fixes the whole training run.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{DType, Device, Module, Tensor, Var, D};
use candle_nn::{Conv1d, Conv1dConfig, Linear};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::error::{CrowdMoveError, Result};

pub const BEAMS: usize = 512;
pub const STACK: usize = 3;
pub const AUX: usize = 4;
pub const CONV1: (usize, usize, usize) = (32, 5, 2);
pub const CONV2: (usize, usize, usize) = (32, 3, 2);
pub const FC1: usize = 256;
pub const FC2: usize = 128;

/// Beams after both convolutions.
pub const fn conv_out_len() -> usize {
    let l1 = (BEAMS - CONV1.1) / CONV1.2 + 1;
    (l1 - CONV2.1) / CONV2.2 + 1
}

/// The network's trainable tensors by name.
pub struct Policy {
    pub vars: Vec<(String, Var)>,
    device: Device,
}

/// One forward pass: action means, log standard deviations, values.
pub struct PolicyOut {
    /// `[B, 2]`: forward speed in [0, 1], yaw rate in [-1, 1].
    pub mean: Tensor,
    /// `[2]`.
    pub log_std: Tensor,
    /// `[B]`.
    pub value: Tensor,
}

/// The tensor names and shapes, in order.
pub fn layout() -> Vec<(&'static str, Vec<usize>)> {
    let flat = CONV2.0 * conv_out_len();
    vec![
        ("conv1.weight", vec![CONV1.0, STACK, CONV1.1]),
        ("conv1.bias", vec![CONV1.0]),
        ("conv2.weight", vec![CONV2.0, CONV1.0, CONV2.1]),
        ("conv2.bias", vec![CONV2.0]),
        ("fc1.weight", vec![FC1, flat]),
        ("fc1.bias", vec![FC1]),
        ("fc2.weight", vec![FC2, FC1 + AUX]),
        ("fc2.bias", vec![FC2]),
        ("actor_v.weight", vec![1, FC2]),
        ("actor_v.bias", vec![1]),
        ("actor_w.weight", vec![1, FC2]),
        ("actor_w.bias", vec![1]),
        ("critic.weight", vec![1, FC2]),
        ("critic.bias", vec![1]),
        ("log_std", vec![2]),
    ]
}

impl Policy {
    /// Fresh weights: uniform in +-1/sqrt(fan_in) (PyTorch's default for
    /// conv and linear layers), small action heads, log std -0.7.
    pub fn init(rng: &mut ChaCha8Rng) -> Result<Self> {
        let device = Device::Cpu;
        let mut vars = Vec::new();
        let mut fan_in = 1;
        for (name, shape) in layout() {
            let n: usize = shape.iter().product();
            if name.ends_with("weight") {
                fan_in = shape[1..].iter().product();
            }
            let data: Vec<f32> = if name == "log_std" {
                vec![-0.7; n]
            } else {
                let mut bound = 1.0 / (fan_in as f32).sqrt();
                if name.starts_with("actor") {
                    bound *= 0.1;
                }
                (0..n).map(|_| rng.gen_range(-bound..bound)).collect()
            };
            let t = Tensor::from_vec(data, shape.as_slice(), &device)?;
            vars.push((name.to_string(), Var::from_tensor(&t)?));
        }
        Ok(Self { vars, device })
    }

    /// Loads weights saved by [`Policy::save`].
    pub fn load(path: &Path) -> Result<Self> {
        let device = Device::Cpu;
        let tensors = candle_core::safetensors::load(path, &device)?;
        let mut vars = Vec::new();
        for (name, shape) in layout() {
            let t = tensors.get(name).ok_or_else(|| CrowdMoveError::Config(format!("{}: missing tensor `{name}`", path.display())))?;
            if t.dims() != shape.as_slice() {
                return Err(CrowdMoveError::Config(format!("{}: tensor `{name}` has shape {:?}, expected {shape:?}", path.display(), t.dims())));
            }
            vars.push((name.to_string(), Var::from_tensor(&t.to_dtype(DType::F32)?)?));
        }
        Ok(Self { vars, device })
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        let map: HashMap<String, Tensor> = self.vars.iter().map(|(n, v)| (n.clone(), v.as_tensor().clone())).collect();
        candle_core::safetensors::save(&map, path)?;
        Ok(())
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    pub fn trainable(&self) -> Vec<Var> {
        self.vars.iter().map(|(_, v)| v.clone()).collect()
    }

    fn t(&self, name: &str) -> Result<&Tensor> {
        self.vars.iter().find(|(n, _)| n == name).map(|(_, v)| v.as_tensor()).ok_or_else(|| CrowdMoveError::Config(format!("no tensor `{name}`")))
    }

    fn linear(&self, name: &str) -> Result<Linear> {
        Ok(Linear::new(self.t(&format!("{name}.weight"))?.clone(), Some(self.t(&format!("{name}.bias"))?.clone())))
    }

    fn conv(&self, name: &str, stride: usize) -> Result<Conv1d> {
        let cfg = Conv1dConfig { stride, ..Default::default() };
        Ok(Conv1d::new(self.t(&format!("{name}.weight"))?.clone(), Some(self.t(&format!("{name}.bias"))?.clone()), cfg))
    }

    /// `scans` `[B, 3, 512]` (normalised), `aux` `[B, 4]` (goal distance,
    /// goal bearing, forward speed, yaw rate).
    ///
    /// candle's `Conv1d`: a hand-gathered im2col with one matrix product
    /// per layer (tried, narrow/reshape/cat in candle) fitted at half its
    /// speed on this machine (262 against 521 samples per second forward
    /// and backward, batches of 256, one thread, measured side by side by
    /// `examples/diagnose.rs`).
    pub fn forward(&self, scans: &Tensor, aux: &Tensor) -> Result<PolicyOut> {
        let x = self.conv("conv1", CONV1.2)?.forward(scans)?.relu()?;
        let x = self.conv("conv2", CONV2.2)?.forward(&x)?.relu()?;
        self.head(&x.flatten_from(1)?, aux)
    }

    /// FC 256 on the flattened convolution features, the join with `aux`,
    /// FC 128 and the three heads.
    fn head(&self, x: &Tensor, aux: &Tensor) -> Result<PolicyOut> {
        let x = self.linear("fc1")?.forward(x)?.relu()?;
        let x = Tensor::cat(&[&x, aux], D::Minus1)?;
        let h = self.linear("fc2")?.forward(&x)?.relu()?;
        let v = candle_nn::ops::sigmoid(&self.linear("actor_v")?.forward(&h)?)?;
        let w = self.linear("actor_w")?.forward(&h)?.tanh()?;
        let value = self.linear("critic")?.forward(&h)?.squeeze(D::Minus1)?;
        Ok(PolicyOut { mean: Tensor::cat(&[&v, &w], D::Minus1)?, log_std: self.t("log_std")?.clone(), value })
    }

    /// Forward on host data: `scans` B x 1536, `aux` B x 4, flattened.
    pub fn forward_host(&self, scans: &[f32], aux: &[f32]) -> Result<(Vec<[f32; 2]>, Vec<f32>, [f32; 2])> {
        let b = aux.len() / AUX;
        let s = Tensor::from_slice(scans, (b, STACK, BEAMS), &self.device)?;
        let a = Tensor::from_slice(aux, (b, AUX), &self.device)?;
        let out = self.forward(&s, &a)?;
        let mean: Vec<Vec<f32>> = out.mean.to_vec2()?;
        let ls: Vec<f32> = out.log_std.to_vec1()?;
        Ok((mean.into_iter().map(|m| [m[0], m[1]]).collect(), out.value.to_vec1()?, [ls[0], ls[1]]))
    }
}

/// Log density of `actions` `[B, 2]` under independent normals.
pub fn log_prob(mean: &Tensor, log_std: &Tensor, actions: &Tensor) -> Result<Tensor> {
    let std = log_std.exp()?;
    let z = actions.broadcast_sub(mean)?.broadcast_div(&std)?;
    let half_ln_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
    let lp = ((z.sqr()? * -0.5)?.broadcast_sub(log_std)? - half_ln_2pi)?;
    Ok(lp.sum(D::Minus1)?)
}
