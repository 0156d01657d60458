//! Weight loading in the spirit of candle's `VarBuilder`: a safetensors file
//! handed out by dotted path under a prefix (`vb.pp("model.2").pp("cv1")`),
//! with shape checks and the full missing name in every error.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use safetensors::{Dtype, SafeTensors};

use crate::error::{EngineError, Result};
use crate::graph::BatchNorm;

/// A tensor as loaded: shape and f32 data.
#[derive(Clone, Debug)]
pub struct HostTensor {
    pub shape: Vec<usize>,
    pub data: Arc<Vec<f32>>,
}

#[derive(Debug)]
struct Store {
    path: PathBuf,
    tensors: HashMap<String, HostTensor>,
    metadata: HashMap<String, String>,
}

/// Largest weights file read whole (the robot's networks are tens of MB).
pub const MAX_WEIGHTS_FILE_BYTES: u64 = 4 << 30;

/// Reads a model or weights file whole, refusing what is not a regular
/// file (a device such as `/dev/zero` never ends, a FIFO may block) or is
/// larger than `max_bytes`, before allocating.
pub fn read_regular_file(path: &Path, max_bytes: u64) -> Result<Vec<u8>> {
    let io = |source| EngineError::Io { path: path.to_path_buf(), source };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(EngineError::Weights { path: path.to_path_buf(), reason: "not a regular file".into() });
    }
    if meta.len() > max_bytes {
        return Err(EngineError::Weights { path: path.to_path_buf(), reason: format!("{} bytes, more than the limit of {max_bytes}", meta.len()) });
    }
    std::fs::read(path).map_err(io)
}

/// A convolution as a checkpoint stores it: weight, bias if any, batch norm if any.
#[derive(Clone, Debug)]
pub struct ConvParts {
    pub weight: HostTensor,
    pub bias: Option<Arc<Vec<f32>>>,
    pub bn: Option<BatchNorm>,
}

#[derive(Clone, Debug)]
pub struct VarBuilder {
    store: Arc<Store>,
    prefix: String,
}

impl VarBuilder {
    /// Reads every tensor of a safetensors file (F32, F16, BF16 or F64, converted to f32).
    pub fn from_safetensors(path: &Path) -> Result<Self> {
        let bytes = read_regular_file(path, MAX_WEIGHTS_FILE_BYTES)?;
        Self::from_bytes(path, &bytes)
    }

    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Self> {
        let werr = |reason: String| EngineError::Weights { path: path.to_path_buf(), reason };
        let st = SafeTensors::deserialize(bytes).map_err(|e| werr(format!("not a valid safetensors file: {e}")))?;
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| werr(format!("bad header: {e}")))?;
        let metadata = header.metadata().clone().unwrap_or_default();
        let mut tensors = HashMap::new();
        for (name, view) in st.tensors() {
            let raw = view.data();
            let data: Vec<f32> = match view.dtype() {
                Dtype::F32 => raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
                Dtype::F64 => raw.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as f32).collect(),
                Dtype::F16 => raw.chunks_exact(2).map(|c| f16_to_f32(u16::from_le_bytes([c[0], c[1]]))).collect(),
                Dtype::BF16 => raw.chunks_exact(2).map(|c| f32::from_bits((u16::from_le_bytes([c[0], c[1]]) as u32) << 16)).collect(),
                other => return Err(werr(format!("tensor `{name}` has unsupported dtype {other:?}"))),
            };
            tensors.insert(name, HostTensor { shape: view.shape().to_vec(), data: Arc::new(data) });
        }
        Ok(Self { store: Arc::new(Store { path: path.to_path_buf(), tensors, metadata }), prefix: String::new() })
    }

    /// Builds a store from tensors in memory (ONNX import, tests).
    pub fn from_tensors(path: &Path, tensors: HashMap<String, HostTensor>) -> Self {
        Self { store: Arc::new(Store { path: path.to_path_buf(), tensors, metadata: HashMap::new() }), prefix: String::new() }
    }

    /// A builder one level down: `vb.pp("cv1")` reads `<prefix>.cv1.*`.
    pub fn pp(&self, name: impl std::fmt::Display) -> Self {
        let prefix = if self.prefix.is_empty() { name.to_string() } else { format!("{}.{name}", self.prefix) };
        Self { store: self.store.clone(), prefix }
    }

    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    pub fn path(&self) -> &Path {
        &self.store.path
    }

    pub fn metadata(&self) -> &HashMap<String, String> {
        &self.store.metadata
    }

    fn full(&self, name: &str) -> String {
        if self.prefix.is_empty() { name.to_string() } else { format!("{}.{name}", self.prefix) }
    }

    pub fn contains(&self, name: &str) -> bool {
        self.store.tensors.contains_key(&self.full(name))
    }

    /// The tensor `name` under this prefix, whatever its shape.
    pub fn get_any(&self, name: &str) -> Result<HostTensor> {
        let full = self.full(name);
        self.store
            .tensors
            .get(&full)
            .cloned()
            .ok_or_else(|| EngineError::MissingTensor { path: self.store.path.clone(), name: full })
    }

    /// The tensor `name`, checked to have `shape` (`None` = any size on that axis).
    pub fn get(&self, name: &str, shape: &[Option<usize>]) -> Result<HostTensor> {
        let t = self.get_any(name)?;
        let fits = t.shape.len() == shape.len() && t.shape.iter().zip(shape).all(|(a, b)| b.is_none_or(|b| *a == b));
        if !fits {
            let expected = shape.iter().map(|d| d.map_or("?".to_string(), |d| d.to_string())).collect::<Vec<_>>().join("x");
            return Err(EngineError::TensorShape { path: self.store.path.clone(), name: self.full(name), actual: t.shape, expected });
        }
        Ok(t)
    }

    /// A convolution's weight `[oc, ic, kh, kw]`, its bias if any and its
    /// batch norm if any: either already fused (`conv.weight` + `conv.bias`)
    /// or Ultralytics' unfused Conv (`conv.weight` +
    /// `bn.{weight,bias,running_mean,running_var}`). The batch norm is
    /// recorded in the graph as it is and folded by the rewrite pass.
    pub fn conv_bn(&self, eps: f32) -> Result<ConvParts> {
        let conv = self.pp("conv");
        let w = conv.get("weight", &[None, None, None, None])?;
        let oc = w.shape[0];
        let bias = if conv.contains("bias") { Some(conv.get("bias", &[Some(oc)])?.data) } else { None };
        if !self.contains("bn.weight") && bias.is_some() {
            return Ok(ConvParts { weight: w, bias, bn: None });
        }
        let bn = self.pp("bn");
        let norm = BatchNorm {
            gamma: bn.get("weight", &[Some(oc)])?.data,
            beta: bn.get("bias", &[Some(oc)])?.data,
            mean: bn.get("running_mean", &[Some(oc)])?.data,
            var: bn.get("running_var", &[Some(oc)])?.data,
            eps,
        };
        Ok(ConvParts { weight: w, bias, bn: Some(norm) })
    }
}

fn f16_to_f32(h: u16) -> f32 {
    let sign = ((h >> 15) as u32) << 31;
    let exp = ((h >> 10) & 0x1f) as u32;
    let frac = (h & 0x3ff) as u32;
    let bits = match (exp, frac) {
        (0, 0) => sign,
        (0, f) => {
            // Subnormal: renormalise.
            let mut e = 127 - 15 + 1;
            let mut f = f;
            while f & 0x400 == 0 {
                f <<= 1;
                e -= 1;
            }
            sign | (e << 23) | ((f & 0x3ff) << 13)
        }
        (0x1f, f) => sign | 0x7f80_0000 | (f << 13),
        (e, f) => sign | ((e + 127 - 15) << 23) | (f << 13),
    };
    f32::from_bits(bits)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store(tensors: &[(&str, Vec<usize>, Vec<f32>)]) -> VarBuilder {
        let map = tensors
            .iter()
            .map(|(n, s, d)| (n.to_string(), HostTensor { shape: s.clone(), data: Arc::new(d.clone()) }))
            .collect();
        VarBuilder::from_tensors(Path::new("test.safetensors"), map)
    }

    #[test]
    fn missing_tensor_error_names_the_full_path() {
        let vb = store(&[]);
        let err = vb.pp("model.2").pp("cv1").get_any("conv.weight").unwrap_err().to_string();
        assert_eq!(err, "test.safetensors: missing tensor `model.2.cv1.conv.weight`");
    }

    #[test]
    fn wrong_shape_error_names_expected_and_actual() {
        let vb = store(&[("a.w", vec![2, 3], vec![0.0; 6])]);
        let err = vb.pp("a").get("w", &[Some(3), None]).unwrap_err().to_string();
        assert!(err.contains("`a.w` has shape [2, 3], expected 3x?"), "{err}");
    }

    /// An unfused Conv hands out its batch norm as stored.
    #[test]
    fn unfused_conv_hands_out_its_batch_norm() {
        let vb = store(&[
            ("m.conv.weight", vec![2, 1, 1, 1], vec![2.0, -1.0]),
            ("m.bn.weight", vec![2], vec![0.5, 3.0]),
            ("m.bn.bias", vec![2], vec![1.0, 0.0]),
            ("m.bn.running_mean", vec![2], vec![4.0, -2.0]),
            ("m.bn.running_var", vec![2], vec![3.0, 8.0]),
        ]);
        let ConvParts { weight: w, bias: b, bn } = vb.pp("m").conv_bn(1e-3).unwrap();
        assert_eq!(*w.data, vec![2.0, -1.0]);
        assert!(b.is_none());
        let bn = bn.expect("batch norm");
        assert_eq!((*bn.gamma).clone(), vec![0.5, 3.0]);
        assert_eq!((*bn.var).clone(), vec![3.0, 8.0]);
        assert_eq!(bn.eps, 1e-3);
        let err = vb.pp("m").pp("x").conv_bn(1e-3).unwrap_err().to_string();
        assert!(err.contains("m.x.conv.weight"), "{err}");
    }

    #[test]
    fn f16_conversion_matches_known_values() {
        assert_eq!(f16_to_f32(0x3c00), 1.0);
        assert_eq!(f16_to_f32(0xc000), -2.0);
        assert_eq!(f16_to_f32(0x3555), 0.333_251_95);
        assert_eq!(f16_to_f32(0x0001), 5.960_464_5e-8);
        assert!(f16_to_f32(0x7c00).is_infinite());
    }
}
