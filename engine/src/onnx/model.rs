//! An ONNX model as plain data: nodes (with attributes), graph inputs and
//! outputs, and every initializer decoded to host tensors, external data
//! files included. This is also the form `sheepdog import-onnx` writes: the
//! initializers as safetensors tensors, the rest as JSON metadata.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::proto::{dtype, ModelProto, NodeProto, TensorProto, ValueInfo};
use crate::error::{EngineError, Result};

/// The `format` metadata value of an `import-onnx` safetensors file.
pub const IMPORTED_FORMAT: &str = "sheepdog-onnx-v1";

/// A host tensor: f32 data or integer data (shapes, indices).
#[derive(Clone, Debug, PartialEq)]
pub enum HostData {
    F32(Vec<f32>),
    I64(Vec<i64>),
}

#[derive(Clone, Debug, PartialEq)]
pub struct ConstTensor {
    pub dims: Vec<usize>,
    pub data: HostData,
}

impl ConstTensor {
    /// Element count (saturating: a tensor's dims were checked when it was made).
    pub fn numel(&self) -> usize {
        self.dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).unwrap_or(usize::MAX)
    }
    /// How many values the data holds (equal to `numel` for a well-formed tensor).
    pub fn values(&self) -> usize {
        match &self.data {
            HostData::F32(v) => v.len(),
            HostData::I64(v) => v.len(),
        }
    }
    pub fn as_i64(&self) -> Vec<i64> {
        match &self.data {
            HostData::I64(v) => v.clone(),
            HostData::F32(v) => v.iter().map(|x| *x as i64).collect(),
        }
    }
    pub fn as_f32(&self) -> Vec<f32> {
        match &self.data {
            HostData::F32(v) => v.clone(),
            HostData::I64(v) => v.iter().map(|x| *x as f32).collect(),
        }
    }
}

/// The graph structure, serialisable as JSON.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct OnnxStructure {
    pub opset: i64,
    pub producer: String,
    pub nodes: Vec<NodeProto>,
    pub inputs: Vec<ValueInfo>,
    pub outputs: Vec<ValueInfo>,
    /// Initializer names and whether each is integer-typed (stored as I64).
    pub initializer_names: Vec<String>,
}

#[derive(Clone, Debug)]
pub struct OnnxModel {
    pub path: PathBuf,
    pub structure: OnnxStructure,
    pub initializers: HashMap<String, ConstTensor>,
}

/// Reads a model file whole: a regular file of at most [`MAX_MODEL_FILE_BYTES`].
fn read_model_file(path: &Path) -> Result<Vec<u8>> {
    crate::weights::read_regular_file(path, MAX_MODEL_FILE_BYTES)
}

impl OnnxModel {
    /// Reads an `.onnx` file and the external data files it references.
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = read_model_file(path)?;
        let proto = ModelProto::decode(&bytes).map_err(|e| EngineError::Weights { path: path.to_path_buf(), reason: format!("malformed ONNX: {e}") })?;
        if proto.graph.nodes.is_empty() {
            return Err(EngineError::Weights { path: path.to_path_buf(), reason: "ONNX graph has no nodes (not an ONNX model?)".into() });
        }
        let opset = proto.opset_import.iter().find(|(d, _)| d.is_empty() || d == "ai.onnx").map_or(0, |(_, v)| *v);
        if opset == 0 {
            return Err(EngineError::Weights { path: path.to_path_buf(), reason: "no default-domain opset in opset_import".into() });
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut initializers = HashMap::new();
        let mut names = Vec::new();
        for t in &proto.graph.initializers {
            let c = decode_tensor(t, dir).map_err(|reason| EngineError::Weights { path: path.to_path_buf(), reason: format!("initializer `{}`: {reason}", t.name) })?;
            names.push(t.name.clone());
            initializers.insert(t.name.clone(), c);
        }
        let init_set: std::collections::HashSet<&String> = names.iter().collect();
        let inputs = proto.graph.inputs.iter().filter(|i| !init_set.contains(&i.name)).cloned().collect();
        Ok(Self {
            path: path.to_path_buf(),
            structure: OnnxStructure {
                opset,
                producer: proto.producer_name,
                nodes: proto.graph.nodes,
                inputs,
                outputs: proto.graph.outputs,
                initializer_names: names,
            },
            initializers,
        })
    }

    /// Writes the model as one self-contained safetensors file: every
    /// initializer a tensor (F32 or I64), the structure as JSON under the
    /// metadata key `sheepdog.onnx`.
    pub fn save_safetensors(&self, out: &Path) -> Result<()> {
        let structure = serde_json::to_string(&self.structure).map_err(|e| EngineError::Weights { path: out.to_path_buf(), reason: e.to_string() })?;
        let raw: Vec<(String, safetensors::Dtype, Vec<usize>, Vec<u8>)> = self
            .structure
            .initializer_names
            .iter()
            .filter_map(|n| self.initializers.get(n).map(|t| (n, t)))
            .map(|(n, t)| match &t.data {
                HostData::F32(v) => (n.clone(), safetensors::Dtype::F32, t.dims.clone(), bytemuck::cast_slice(v).to_vec()),
                HostData::I64(v) => (n.clone(), safetensors::Dtype::I64, t.dims.clone(), bytemuck::cast_slice(v).to_vec()),
            })
            .collect();
        let views = raw
            .iter()
            .map(|(n, d, s, b)| safetensors::tensor::TensorView::new(*d, s.clone(), b).map(|v| (n.clone(), v)))
            .collect::<std::result::Result<Vec<_>, _>>()
            .map_err(|e| EngineError::Weights { path: out.to_path_buf(), reason: e.to_string() })?;
        let meta = HashMap::from([("sheepdog.onnx".to_string(), structure), ("format".to_string(), IMPORTED_FORMAT.to_string())]);
        safetensors::serialize_to_file(views, &Some(meta), out).map_err(|e| EngineError::Weights { path: out.to_path_buf(), reason: e.to_string() })
    }

    /// Reads a file written by [`save_safetensors`](Self::save_safetensors).
    pub fn load_safetensors(path: &Path) -> Result<Self> {
        let bytes = read_model_file(path)?;
        let werr = |reason: String| EngineError::Weights { path: path.to_path_buf(), reason };
        let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| werr(format!("not a valid safetensors file: {e}")))?;
        let json = header
            .metadata()
            .as_ref()
            .and_then(|m| m.get("sheepdog.onnx"))
            .ok_or_else(|| werr("no `sheepdog.onnx` metadata: not written by `sheepdog import-onnx`".into()))?;
        let structure: OnnxStructure = serde_json::from_str(json).map_err(|e| werr(format!("bad graph metadata: {e}")))?;
        let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| werr(format!("not a valid safetensors file: {e}")))?;
        let mut initializers = HashMap::new();
        for (name, view) in st.tensors() {
            let dims = view.shape().to_vec();
            let data = match view.dtype() {
                safetensors::Dtype::F32 => HostData::F32(bytemuck::pod_collect_to_vec(view.data())),
                safetensors::Dtype::I64 => HostData::I64(bytemuck::pod_collect_to_vec(view.data())),
                other => return Err(werr(format!("tensor `{name}` has dtype {other:?}"))),
            };
            initializers.insert(name, ConstTensor { dims, data });
        }
        Ok(Self { path: path.to_path_buf(), structure, initializers })
    }
}

/// Most elements one tensor read from a file (or folded from one) may hold:
/// 2^28 (1 GiB of f32). Far above any tensor of the robot's networks, far
/// below what a crafted dims list would make the host allocate.
pub const MAX_TENSOR_ELEMENTS: usize = 1 << 28;

/// Largest `.onnx` file read (protobuf itself cannot encode more than 2 GiB).
pub const MAX_MODEL_FILE_BYTES: u64 = 2 << 30;

/// Element count of `dims`, with overflow and the [`MAX_TENSOR_ELEMENTS`] cap as errors.
pub fn checked_numel(dims: &[usize]) -> std::result::Result<usize, String> {
    let n = dims.iter().try_fold(1usize, |acc, &d| acc.checked_mul(d)).ok_or_else(|| format!("dims {dims:?}: the element count overflows"))?;
    if n > MAX_TENSOR_ELEMENTS {
        return Err(format!("dims {dims:?}: {n} elements, more than the limit of {MAX_TENSOR_ELEMENTS}"));
    }
    Ok(n)
}

/// Bytes per element on the wire of an ONNX data type.
fn element_bytes(data_type: i32) -> u64 {
    match data_type {
        dtype::FLOAT | dtype::INT32 => 4,
        dtype::INT64 | dtype::DOUBLE => 8,
        dtype::FLOAT16 => 2,
        _ => 1,
    }
}

/// Resolves an external-data `location` against the model's directory: a
/// relative path with no `..`, which, with every symlink resolved, names a
/// regular file inside that directory. Anything else could make a model
/// file read (and embed in its import) any file the user can read, or a
/// device that never ends.
pub fn resolve_external_location(dir: &Path, location: &str) -> std::result::Result<PathBuf, String> {
    use std::path::Component;
    let rel = Path::new(location);
    if location.is_empty() {
        return Err("external data location is empty".into());
    }
    if rel.is_absolute() || rel.components().any(|c| matches!(c, Component::RootDir | Component::Prefix(_))) {
        return Err(format!("external data location `{location}` is an absolute path; it must be relative to the model's directory"));
    }
    if rel.components().any(|c| matches!(c, Component::ParentDir)) {
        return Err(format!("external data location `{location}` contains `..`; it must stay inside the model's directory"));
    }
    let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
    let base = dir.canonicalize().map_err(|e| format!("model directory {}: {e}", dir.display()))?;
    let joined = base.join(rel);
    let file = joined.canonicalize().map_err(|e| format!("external data file {}: {e}", joined.display()))?;
    if !file.starts_with(&base) {
        return Err(format!("external data location `{location}` resolves to {}, outside the model's directory {}", file.display(), base.display()));
    }
    let meta = std::fs::metadata(&file).map_err(|e| format!("external data file {}: {e}", file.display()))?;
    if !meta.is_file() {
        return Err(format!("external data location `{location}` ({}) is not a regular file", file.display()));
    }
    Ok(file)
}

/// Reads exactly the bytes of an external-data tensor: `offset` and
/// `length` checked against each other, against what the dims need and
/// against the file's length before anything is allocated.
fn read_external(t: &TensorProto, dir: &Path, needed: u64) -> std::result::Result<Vec<u8>, String> {
    use std::io::{Read, Seek, SeekFrom};
    let get = |k: &str| t.external_data.iter().find(|(key, _)| key == k).map(|(_, v)| v.as_str());
    let location = get("location").ok_or("external data without a location")?;
    let parse = |key: &str, default: u64| -> std::result::Result<u64, String> {
        match get(key) {
            None => Ok(default),
            Some(s) => s.trim().parse::<u64>().map_err(|_| format!("external data `{location}`: {key} `{s}` is not a non-negative integer")),
        }
    };
    let offset = parse("offset", 0)?;
    let length = parse("length", needed)?;
    if length != needed {
        return Err(format!("external data `{location}`: length {length} bytes, its dims need {needed}"));
    }
    let end = offset.checked_add(length).ok_or_else(|| format!("external data `{location}`: offset {offset} + length {length} overflows"))?;
    let file = resolve_external_location(dir, location)?;
    let mut f = std::fs::File::open(&file).map_err(|e| format!("external data file {}: {e}", file.display()))?;
    let file_len = f.metadata().map_err(|e| format!("external data file {}: {e}", file.display()))?.len();
    if end > file_len {
        return Err(format!("external data `{location}`: bytes {offset}..{end} beyond the end of {} ({file_len} bytes)", file.display()));
    }
    let len = usize::try_from(length).map_err(|_| format!("external data `{location}`: length {length} does not fit in memory"))?;
    f.seek(SeekFrom::Start(offset)).map_err(|e| format!("external data file {}: {e}", file.display()))?;
    let mut raw = vec![0u8; len];
    f.read_exact(&mut raw).map_err(|e| format!("external data file {}: reading {len} bytes at {offset}: {e}", file.display()))?;
    Ok(raw)
}

/// Decodes a TensorProto (raw, typed fields, or external data next to the
/// model in `dir`). Element counts are checked (overflow, the
/// [`MAX_TENSOR_ELEMENTS`] cap) before anything is allocated.
pub fn decode_tensor(t: &TensorProto, dir: &Path) -> std::result::Result<ConstTensor, String> {
    let dims: Vec<usize> = t.dims.iter().map(|&d| usize::try_from(d).map_err(|_| format!("negative dimension {d} in {:?}", t.dims))).collect::<std::result::Result<_, _>>()?;
    let numel = checked_numel(&dims)?;
    let raw: Vec<u8> = if t.data_location == 1 {
        // numel <= 2^28 and elements <= 8 bytes: no overflow.
        read_external(t, dir, numel as u64 * element_bytes(t.data_type))?
    } else {
        t.raw_data.clone()
    };
    let data = match t.data_type {
        dtype::FLOAT => {
            if !raw.is_empty() {
                HostData::F32(raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
            } else {
                HostData::F32(t.float_data.clone())
            }
        }
        dtype::DOUBLE => {
            if !raw.is_empty() {
                HostData::F32(raw.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as f32).collect())
            } else {
                HostData::F32(t.double_data.iter().map(|&d| d as f32).collect())
            }
        }
        dtype::INT64 => {
            if !raw.is_empty() {
                HostData::I64(raw.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect())
            } else {
                HostData::I64(t.int64_data.clone())
            }
        }
        dtype::INT32 | dtype::INT8 | dtype::UINT8 | dtype::BOOL => {
            if !raw.is_empty() {
                match t.data_type {
                    dtype::INT32 => HostData::I64(raw.chunks_exact(4).map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as i64).collect()),
                    dtype::INT8 => HostData::I64(raw.iter().map(|&b| b as i8 as i64).collect()),
                    _ => HostData::I64(raw.iter().map(|&b| b as i64).collect()),
                }
            } else {
                HostData::I64(t.int32_data.clone())
            }
        }
        other => return Err(format!("unsupported data type {other}")),
    };
    let len = match &data {
        HostData::F32(v) => v.len(),
        HostData::I64(v) => v.len(),
    };
    if len != numel {
        return Err(format!("holds {len} values, its dims {dims:?} need {numel}"));
    }
    Ok(ConstTensor { dims, data })
}
