//! ONNX graph -> engine graph. Nodes are visited in order (ONNX requires a
//! topological order). A value is either a host constant (initializers,
//! `Constant`, and everything computed only from constants: the shape
//! arithmetic of `Shape`/`Gather`/`Concat`/`Reshape`... is folded here) or a
//! runtime tensor in the engine graph with its logical ONNX dims. Runtime
//! tensors of any rank are stored row-major; an op that needs a particular
//! 4-D view gets it through a free `Reshape` alias.
//!
//! Nodes are recorded as they are (a BatchNormalization as a batch-norm op,
//! an activation as an activation op): folding and fusing is the engine's
//! rewrite pass, the same for every model.

use std::collections::HashMap;
use std::sync::Arc;

use super::model::{checked_numel, ConstTensor, HostData, OnnxModel};
use super::proto::{AttrValue, NodeProto};
use crate::error::{EngineError, Result};
use crate::graph::{Activation, BatchNorm, BinaryOp, Conv2d, Graph, Op, Shape, ValueId};

/// Largest kernel size, stride, dilation, pad or upsampling factor a node
/// may ask for: far above any real network, and small enough that shape
/// arithmetic on it cannot overflow.
pub const MAX_SPATIAL: i64 = 1 << 16;

/// Most elements one constant folded while importing may hold (2^24): the
/// shape arithmetic of real networks folds a few hundred.
pub const MAX_FOLD_ELEMENTS: usize = 1 << 24;

/// Elements all constants folded while importing may hold together.
pub const MAX_FOLDED_ELEMENTS: usize = 1 << 27;

/// Elements all the tensors a graph computes may hold together, counted
/// before the rewrite pass fuses ops and the planner reuses buffers (2^32):
/// recorded as the network states them (batch norms and activations apart),
/// OSNet x0.25 computes 5.9 M per crop (720 crops fit).
pub const MAX_RUNTIME_ELEMENTS: usize = 1 << 32;

#[derive(Clone, Copy, Debug, Default)]
pub struct ImportOptions {
    /// Overrides the batch (first) dimension of every graph input; reshape
    /// targets that hard-code the exported batch follow it.
    pub batch: Option<usize>,
}

/// The imported graph with the ONNX names and logical dims of its inputs and outputs.
pub struct Imported {
    pub graph: Graph,
    pub input_names: Vec<String>,
    pub input_dims: Vec<Vec<usize>>,
    pub output_names: Vec<String>,
    pub output_dims: Vec<Vec<usize>>,
}

#[derive(Clone, Debug)]
enum Val {
    Const(ConstTensor),
    Rt { id: ValueId, dims: Vec<usize> },
}

/// Stores logical dims as a 4-D shape: left-padded with 1s, or with the
/// leading axes folded into N beyond rank 4.
pub fn to_shape(dims: &[usize]) -> Shape {
    match dims.len() {
        0 => Shape::new(1, 1, 1, 1),
        1 => Shape::new(1, 1, 1, dims[0]),
        2 => Shape::new(1, 1, dims[0], dims[1]),
        3 => Shape::new(1, dims[0], dims[1], dims[2]),
        r => Shape::new(dims[..r - 3].iter().product(), dims[r - 3], dims[r - 2], dims[r - 1]),
    }
}

struct Importer<'a> {
    model: &'a OnnxModel,
    g: Graph,
    vals: HashMap<String, Val>,
    opts: ImportOptions,
    exported_batch: Option<usize>,
    /// Elements folded so far, against [`MAX_FOLDED_ELEMENTS`].
    folded_elements: usize,
    /// Elements of every computed tensor so far, against [`MAX_RUNTIME_ELEMENTS`].
    runtime_elements: usize,
}

/// Imports `model` as a graph of its own (inputs become graph inputs).
pub fn import(model: &OnnxModel, opts: ImportOptions) -> Result<Imported> {
    import_into(model, opts, Graph::new(), None)
}

/// Imports `model` into `graph`; with `feed`, the model's inputs are those
/// existing values (e.g. a letterbox op's output) instead of new graph inputs.
pub fn import_into(model: &OnnxModel, opts: ImportOptions, graph: Graph, feed: Option<&[ValueId]>) -> Result<Imported> {
    let mut imp = Importer { model, g: graph, vals: HashMap::new(), opts, exported_batch: None, folded_elements: 0, runtime_elements: 0 };
    for (name, t) in &model.initializers {
        imp.vals.insert(name.clone(), Val::Const(t.clone()));
    }
    let (mut input_names, mut input_dims) = (Vec::new(), Vec::new());
    for info in &model.structure.inputs {
        let mut dims = Vec::new();
        for (k, d) in info.dims.iter().enumerate() {
            let d = match (k, d, opts.batch) {
                (0, _, Some(b)) => b,
                (_, Some(d), _) if *d > 0 => usize::try_from(*d).map_err(|_| imp.err_at(&info.name, "input", &format!("dimension {d} does not fit in memory")))?,
                _ => return Err(imp.err_at(&info.name, "input", "has a dynamic dimension; give it a size (batch option) or export with static shapes")),
            };
            dims.push(d);
        }
        let numel = checked_numel(&dims).map_err(|r| imp.err_at(&info.name, "input", &r))?;
        imp.exported_batch = info.dims.first().copied().flatten().filter(|d| *d > 0).and_then(|d| usize::try_from(d).ok());
        let id = match feed.and_then(|f| f.get(input_names.len())) {
            Some(&v) => {
                if imp.g.shape(v).numel() != numel {
                    return Err(imp.err_at(&info.name, "input", &format!("fed a tensor of shape {}, the model wants {dims:?}", imp.g.shape(v))));
                }
                imp.view(v, to_shape(&dims), &info.name)?
            }
            None => imp.g.input(to_shape(&dims)),
        };
        imp.vals.insert(info.name.clone(), Val::Rt { id, dims: dims.clone() });
        input_names.push(info.name.clone());
        input_dims.push(dims);
    }
    for (i, node) in model.structure.nodes.iter().enumerate() {
        imp.node(node).map_err(|e| match e {
            EngineError::Graph { reason, .. } | EngineError::Input(reason) => imp.err(node, i, reason),
            other => other,
        })?;
    }
    let (mut output_names, mut output_dims) = (Vec::new(), Vec::new());
    for info in &model.structure.outputs {
        match imp.vals.get(&info.name) {
            Some(Val::Rt { id, dims }) => {
                imp.g.mark_output(*id);
                output_names.push(info.name.clone());
                output_dims.push(dims.clone());
            }
            Some(Val::Const(_)) => return Err(imp.err_at(&info.name, "output", "is a constant: nothing to compute")),
            None => return Err(imp.err_at(&info.name, "output", "is never produced")),
        }
    }
    Ok(Imported { graph: imp.g, input_names, input_dims, output_names, output_dims })
}

fn attr_i(n: &NodeProto, name: &str, default: i64) -> i64 {
    match n.attr(name) {
        Some(AttrValue::Int(v)) => *v,
        _ => default,
    }
}

fn attr_f(n: &NodeProto, name: &str, default: f32) -> f32 {
    match n.attr(name) {
        Some(AttrValue::Float(v)) => *v,
        _ => default,
    }
}

fn attr_ints(n: &NodeProto, name: &str) -> Option<Vec<i64>> {
    match n.attr(name) {
        Some(AttrValue::Ints(v)) => Some(v.clone()),
        _ => None,
    }
}

fn attr_s(n: &NodeProto, name: &str) -> Option<String> {
    match n.attr(name) {
        Some(AttrValue::String(v)) => Some(String::from_utf8_lossy(v).into_owned()),
        _ => None,
    }
}

/// Normalises a possibly negative axis.
fn axis(a: i64, rank: usize) -> std::result::Result<usize, String> {
    let r = rank as i64;
    let a2 = if a < 0 { a + r } else { a };
    if a2 < 0 || a2 >= r {
        return Err(format!("axis {a} out of range for rank {rank}"));
    }
    Ok(a2 as usize)
}

/// The name of a node's `i`-th input, or an error saying it is missing.
fn input_name(n: &NodeProto, i: usize) -> std::result::Result<&str, String> {
    match n.inputs.get(i) {
        Some(s) if !s.is_empty() => Ok(s),
        Some(_) => Err(format!("input {i} is empty (an omitted optional input where one is needed)")),
        None => Err(format!("input {i} is missing (the node has {} inputs)", n.inputs.len())),
    }
}

/// A size-like attribute value (kernel, stride, dilation, pad, group) in `min..=MAX_SPATIAL`.
fn spatial(v: i64, what: &str, min: i64) -> std::result::Result<usize, String> {
    if v < min || v > MAX_SPATIAL {
        return Err(format!("{what} {v} is outside {min}..={MAX_SPATIAL}"));
    }
    Ok(v as usize)
}

/// An integer attribute list of exactly `len` entries, each checked by [`spatial`].
fn spatial_list(v: &[i64], len: usize, what: &str, min: i64) -> std::result::Result<Vec<usize>, String> {
    if v.len() != len {
        return Err(format!("{what} {v:?} must have {len} entries (2-D only)"));
    }
    v.iter().map(|&x| spatial(x, what, min)).collect()
}

/// The axis and output dims of a concatenation, checking that every part
/// has the first's rank and dims outside the axis.
fn concat_dims(parts: &[&[usize]], axis_attr: i64) -> std::result::Result<(usize, Vec<usize>), String> {
    let first = parts.first().ok_or("Concat needs at least one input")?;
    let ax = axis(axis_attr, first.len())?;
    let mut dims = first.to_vec();
    let mut total = 0usize;
    for (k, d) in parts.iter().enumerate() {
        if d.len() != first.len() || d[..ax] != first[..ax] || d[ax + 1..] != first[ax + 1..] {
            return Err(format!("input {k} has dims {d:?}, input 0 {first:?}: they differ outside axis {ax}"));
        }
        total = total.checked_add(d[ax]).ok_or("concatenated axis overflows")?;
    }
    dims[ax] = total;
    checked_numel(&dims)?;
    Ok((ax, dims))
}

fn strides_of(dims: &[usize]) -> Vec<usize> {
    let mut s = vec![1; dims.len()];
    for i in (0..dims.len().saturating_sub(1)).rev() {
        s[i] = s[i + 1] * dims[i + 1];
    }
    s
}

/// Numpy broadcast of two dims lists (right-aligned).
fn broadcast_dims(a: &[usize], b: &[usize]) -> std::result::Result<Vec<usize>, String> {
    let r = a.len().max(b.len());
    let mut out = vec![0; r];
    for i in 0..r {
        let da = if i + a.len() >= r { a[i + a.len() - r] } else { 1 };
        let db = if i + b.len() >= r { b[i + b.len() - r] } else { 1 };
        out[i] = match (da, db) {
            _ if da == db => da,
            (1, d) | (d, 1) => d,
            _ => return Err(format!("dims {a:?} and {b:?} do not broadcast")),
        };
    }
    Ok(out)
}

/// Index into a right-aligned broadcast operand of `dims` for output coordinates.
fn bcast_index(coord: &[usize], dims: &[usize]) -> usize {
    let off = coord.len() - dims.len();
    let st = strides_of(dims);
    dims.iter().enumerate().map(|(i, &d)| if d == 1 { 0 } else { coord[off + i] * st[i] }).sum()
}

fn coords(mut i: usize, dims: &[usize]) -> Vec<usize> {
    let mut c = vec![0; dims.len()];
    for k in (0..dims.len()).rev() {
        c[k] = i % dims[k].max(1);
        i /= dims[k].max(1);
    }
    c
}

impl Importer<'_> {
    /// Where external data of `Constant` tensors is looked up: beside the model.
    fn model_dir(&self) -> &std::path::Path {
        self.model.path.parent().unwrap_or(std::path::Path::new("."))
    }

    fn err(&self, n: &NodeProto, index: usize, reason: impl Into<String>) -> EngineError {
        let node = if n.name.is_empty() { format!("#{index}") } else { n.name.clone() };
        EngineError::Onnx { path: self.model.path.clone(), node, op_type: n.op_type.clone(), reason: reason.into() }
    }

    fn err_at(&self, name: &str, what: &str, reason: &str) -> EngineError {
        EngineError::Onnx { path: self.model.path.clone(), node: name.into(), op_type: what.into(), reason: reason.into() }
    }

    /// The element count of a tensor of `dims` about to be folded, checked
    /// against the per-tensor cap and what is left of the folding budget,
    /// before anything is allocated.
    fn fold_room(&self, dims: &[usize]) -> std::result::Result<usize, String> {
        let n = checked_numel(dims)?;
        if n > MAX_FOLD_ELEMENTS {
            return Err(format!("folding a constant of {n} elements (dims {dims:?}): more than the limit of {MAX_FOLD_ELEMENTS} for a constant computed while importing"));
        }
        if self.folded_elements.saturating_add(n) > MAX_FOLDED_ELEMENTS {
            return Err(format!("folding a constant of {n} elements (dims {dims:?}) would take the constants folded so far past {MAX_FOLDED_ELEMENTS} elements"));
        }
        Ok(n)
    }

    fn get(&self, name: &str) -> std::result::Result<&Val, String> {
        self.vals.get(name).ok_or_else(|| format!("input `{name}` is not produced by any earlier node"))
    }

    fn constant(&self, name: &str) -> std::result::Result<&ConstTensor, String> {
        match self.get(name)? {
            Val::Const(c) => Ok(c),
            Val::Rt { .. } => Err(format!("input `{name}` must be a constant (computed at run time here)")),
        }
    }

    fn runtime(&self, name: &str) -> std::result::Result<(ValueId, Vec<usize>), String> {
        match self.get(name)? {
            Val::Rt { id, dims } => Ok((*id, dims.clone())),
            Val::Const(_) => Err(format!("input `{name}` is a constant where a computed tensor is expected (constant operands are not supported)")),
        }
    }

    /// `id` seen with `shape` (a free alias when the storage shape differs).
    fn view(&mut self, id: ValueId, shape: Shape, label: &str) -> Result<ValueId> {
        if self.g.shape(id) == shape {
            return Ok(id);
        }
        self.g.push(Op::Reshape { shape }, &[id], format!("{label}.view"))
    }

    /// Appends an op that computes a new tensor (views are free aliases and
    /// not counted); its size and the graph's total are checked here, before
    /// any backend allocates buffers for them.
    fn push(&mut self, op: Op, inputs: &[ValueId], label: &str) -> Result<ValueId> {
        let v = self.g.push(op, inputs, label.to_string())?;
        let s = self.g.shape(v);
        let numel = checked_numel(&[s.n, s.c, s.h, s.w]).map_err(|r| EngineError::Input(format!("output {s}: {r}")))?;
        self.runtime_elements = self.runtime_elements.saturating_add(numel);
        if self.runtime_elements > MAX_RUNTIME_ELEMENTS {
            return Err(EngineError::Input(format!("output {s} takes the graph's computed tensors past {MAX_RUNTIME_ELEMENTS} elements in all")));
        }
        Ok(v)
    }

    /// Records a runtime tensor; its size is checked here, before any
    /// backend allocates a buffer for it.
    fn set_rt(&mut self, name: &str, id: ValueId, dims: Vec<usize>) -> Result<()> {
        checked_numel(&dims).map_err(|r| EngineError::Input(format!("output `{name}`: {r}")))?;
        self.vals.insert(name.to_string(), Val::Rt { id, dims });
        Ok(())
    }

    fn set_const(&mut self, name: &str, t: ConstTensor) {
        self.vals.insert(name.to_string(), Val::Const(t));
    }

    fn node(&mut self, n: &NodeProto) -> Result<()> {
        if !n.domain.is_empty() && n.domain != "ai.onnx" {
            return Err(EngineError::Input(format!("operator domain `{}` is not supported", n.domain)));
        }
        let present: Vec<&String> = n.inputs.iter().filter(|i| !i.is_empty()).collect();
        let all_const = present.iter().all(|i| matches!(self.vals.get(*i), Some(Val::Const(_))));
        if all_const && n.op_type != "Shape" {
            if let Some(folded) = self.fold(n).map_err(EngineError::Input)? {
                let out = n.outputs.first().filter(|o| !o.is_empty()).ok_or_else(|| EngineError::Input("node has no output".into()))?;
                let numel = self.fold_room(&folded.dims).map_err(EngineError::Input)?;
                self.folded_elements += numel;
                self.set_const(out, folded);
                return Ok(());
            }
        }
        self.runtime_node(n)
    }

    /// Host evaluation of a node on constants; `None` when the op has no
    /// constant form here (it then runs as a runtime op, or errors).
    fn fold(&self, n: &NodeProto) -> std::result::Result<Option<ConstTensor>, String> {
        let c = |i: usize| -> std::result::Result<&ConstTensor, String> { self.constant(input_name(n, i)?) };
        // The first value of a constant that must hold at least one.
        let first = |i: usize| -> std::result::Result<i64, String> {
            c(i)?.as_i64().first().copied().ok_or_else(|| format!("input {i} (`{}`) is empty; a value is needed", n.inputs[i]))
        };
        let opt = |i: usize| n.inputs.get(i).filter(|s| !s.is_empty()).and_then(|name| self.constant(name).ok());
        let i64s = |dims: Vec<usize>, v: Vec<i64>| ConstTensor { dims, data: HostData::I64(v) };
        Ok(Some(match n.op_type.as_str() {
            "Constant" => {
                if let Some(AttrValue::Tensor(t)) = n.attr("value") {
                    super::model::decode_tensor(t, self.model_dir())?
                } else if let Some(AttrValue::Float(f)) = n.attr("value_float") {
                    ConstTensor { dims: vec![], data: HostData::F32(vec![*f]) }
                } else if let Some(AttrValue::Int(i)) = n.attr("value_int") {
                    i64s(vec![], vec![*i])
                } else if let Some(v) = attr_ints(n, "value_ints") {
                    i64s(vec![v.len()], v)
                } else if let Some(AttrValue::Floats(v)) = n.attr("value_floats") {
                    ConstTensor { dims: vec![v.len()], data: HostData::F32(v.clone()) }
                } else {
                    return Err("Constant without a supported value attribute".into());
                }
            }
            "Identity" | "Dropout" => c(0)?.clone(),
            "Cast" => {
                let t = c(0)?;
                match attr_i(n, "to", 1) {
                    1 | 10 | 11 => ConstTensor { dims: t.dims.clone(), data: HostData::F32(t.as_f32()) },
                    _ => i64s(t.dims.clone(), t.as_i64()),
                }
            }
            "Gather" => {
                let (data, idx) = (c(0)?, c(1)?);
                let ax = axis(attr_i(n, "axis", 0), data.dims.len())?;
                let outer: usize = data.dims[..ax].iter().product();
                let inner: usize = data.dims[ax + 1..].iter().product();
                let len = data.dims[ax] as i64;
                let mut out_dims = data.dims[..ax].to_vec();
                out_dims.extend(&idx.dims);
                out_dims.extend(&data.dims[ax + 1..]);
                self.fold_room(&out_dims)?;
                let indices: Vec<usize> = idx
                    .as_i64()
                    .iter()
                    .map(|&i| {
                        let j = if i < 0 { i + len } else { i };
                        if j < 0 || j >= len { Err(format!("gather index {i} out of range {len}")) } else { Ok(j as usize) }
                    })
                    .collect::<std::result::Result<_, _>>()?;
                let dims = out_dims;
                let at = |o: usize, j: usize, k: usize| (o * data.dims[ax] + j) * inner + k;
                let mut picks = Vec::with_capacity(outer * indices.len() * inner);
                for o in 0..outer {
                    for &j in &indices {
                        picks.extend((0..inner).map(|k| at(o, j, k)));
                    }
                }
                let short = || format!("input `{}` holds fewer values than its dims {:?}", n.inputs[0], data.dims);
                match &data.data {
                    HostData::I64(v) => i64s(dims, picks.iter().map(|&i| v.get(i).copied()).collect::<Option<_>>().ok_or_else(short)?),
                    HostData::F32(v) => ConstTensor { dims, data: HostData::F32(picks.iter().map(|&i| v.get(i).copied()).collect::<Option<_>>().ok_or_else(short)?) },
                }
            }
            "Unsqueeze" | "Squeeze" => {
                let t = c(0)?;
                let axes = attr_ints(n, "axes").or_else(|| opt(1).map(|a| a.as_i64())).unwrap_or_default();
                ConstTensor { dims: squeeze_dims(&n.op_type, &t.dims, &axes)?, data: t.data.clone() }
            }
            "Concat" => {
                let parts: Vec<&ConstTensor> = (0..n.inputs.len()).filter(|&i| !n.inputs[i].is_empty()).map(c).collect::<std::result::Result<_, _>>()?;
                let dims_of: Vec<&[usize]> = parts.iter().map(|p| p.dims.as_slice()).collect();
                let (ax, dims) = concat_dims(&dims_of, attr_i(n, "axis", 0))?;
                self.fold_room(&dims)?;
                let outer: usize = dims[..ax].iter().product();
                let is_int = parts.iter().all(|p| matches!(p.data, HostData::I64(_)));
                let (mut fi, mut ff) = (Vec::new(), Vec::new());
                let (ints, floats): (Vec<Vec<i64>>, Vec<Vec<f32>>) = if is_int { (parts.iter().map(|p| p.as_i64()).collect(), Vec::new()) } else { (Vec::new(), parts.iter().map(|p| p.as_f32()).collect()) };
                for o in 0..outer {
                    for (k, p) in parts.iter().enumerate() {
                        let chunk = p.numel() / outer.max(1);
                        let range = o * chunk..(o + 1) * chunk;
                        let short = || format!("input {k} holds fewer values than its dims {:?}", p.dims);
                        if is_int {
                            fi.extend_from_slice(ints[k].get(range).ok_or_else(short)?);
                        } else {
                            ff.extend_from_slice(floats[k].get(range).ok_or_else(short)?);
                        }
                    }
                }
                if is_int { i64s(dims, fi) } else { ConstTensor { dims, data: HostData::F32(ff) } }
            }
            "Reshape" => {
                let t = c(0)?;
                let dims = reshape_dims(&t.dims, &c(1)?.as_i64(), attr_i(n, "allowzero", 0) != 0)?;
                ConstTensor { dims, data: t.data.clone() }
            }
            "Slice" => {
                let t = c(0)?;
                let (starts, ends) = (c(1)?.as_i64(), c(2)?.as_i64());
                let axes = opt(3).map(|a| a.as_i64()).unwrap_or_else(|| (0..starts.len() as i64).collect());
                let steps = opt(4).map(|a| a.as_i64()).unwrap_or_else(|| vec![1; starts.len()]);
                if t.dims.len() != 1 || axes.len() != 1 || starts.len() != 1 || ends.len() != 1 || steps != [1] {
                    return Ok(None);
                }
                let len = t.dims[0] as i64;
                let clampi = |v: i64| if v < 0 { v.saturating_add(len).max(0) } else { v.min(len) };
                let (s, e) = (clampi(starts[0]) as usize, clampi(ends[0]).max(clampi(starts[0])) as usize);
                let short = || format!("input `{}` holds fewer values than its dims {:?}", n.inputs[0], t.dims);
                match &t.data {
                    HostData::I64(v) => i64s(vec![e - s], v.get(s..e).ok_or_else(short)?.to_vec()),
                    HostData::F32(v) => ConstTensor { dims: vec![e - s], data: HostData::F32(v.get(s..e).ok_or_else(short)?.to_vec()) },
                }
            }
            "Range" => {
                let (s, l, d) = (first(0)?, first(1)?, first(2)?);
                if d == 0 {
                    return Err("Range with delta 0".into());
                }
                // ONNX: max(ceil((limit - start) / delta), 0) elements, in i128 so no
                // start/limit pair can overflow.
                let (s2, l2, d2) = (s as i128, l as i128, d as i128);
                let count = ((l2 - s2 + d2 - d2.signum()) / d2).max(0);
                let count = usize::try_from(count).map_err(|_| format!("Range({s}, {l}, {d}) has {count} elements"))?;
                self.fold_room(&[count])?;
                let v: Vec<i64> = (0..count as i128).map(|k| (s2 + k * d2) as i64).collect();
                i64s(vec![v.len()], v)
            }
            "ConstantOfShape" => {
                let dims: Vec<usize> = c(0)?.as_i64().iter().map(|&d| usize::try_from(d).map_err(|_| format!("shape {:?} has a negative dimension", c(0).map(|t| t.as_i64()).unwrap_or_default()))).collect::<std::result::Result<_, _>>()?;
                let numel = self.fold_room(&dims)?;
                match n.attr("value") {
                    Some(AttrValue::Tensor(t)) => {
                        let v = super::model::decode_tensor(t, self.model_dir())?;
                        match v.data {
                            HostData::I64(x) => i64s(dims, vec![x.first().copied().unwrap_or(0); numel]),
                            HostData::F32(x) => ConstTensor { dims, data: HostData::F32(vec![x.first().copied().unwrap_or(0.0); numel]) },
                        }
                    }
                    _ => ConstTensor { dims, data: HostData::F32(vec![0.0; numel]) },
                }
            }
            "Add" | "Sub" | "Mul" | "Div" => {
                let (a, b) = (c(0)?, c(1)?);
                let dims = broadcast_dims(&a.dims, &b.dims)?;
                let numel = self.fold_room(&dims)?;
                if a.numel() != a.values() || b.numel() != b.values() {
                    return Err("an operand holds a different number of values than its dims".into());
                }
                let both_int = matches!((&a.data, &b.data), (HostData::I64(_), HostData::I64(_)));
                if both_int {
                    let (x, y) = (a.as_i64(), b.as_i64());
                    let v = (0..numel)
                        .map(|i| {
                            let cd = coords(i, &dims);
                            let (p, q) = (x[bcast_index(&cd, &a.dims)], y[bcast_index(&cd, &b.dims)]);
                            let r = match n.op_type.as_str() {
                                "Add" => p.checked_add(q),
                                "Sub" => p.checked_sub(q),
                                "Mul" => p.checked_mul(q),
                                _ => p.checked_div(q),
                            };
                            r.ok_or_else(|| format!("integer {} of {p} and {q} overflows or divides by zero", n.op_type))
                        })
                        .collect::<std::result::Result<_, _>>()?;
                    i64s(dims, v)
                } else {
                    let (x, y) = (a.as_f32(), b.as_f32());
                    let op = binary_op(&n.op_type);
                    let v: Vec<f32> = (0..numel)
                        .map(|i| {
                            let cd = coords(i, &dims);
                            op.apply(x[bcast_index(&cd, &a.dims)], y[bcast_index(&cd, &b.dims)])
                        })
                        .collect();
                    ConstTensor { dims, data: HostData::F32(v) }
                }
            }
            _ => return Ok(None),
        }))
    }

    fn runtime_node(&mut self, n: &NodeProto) -> Result<()> {
        let label = if n.name.is_empty() { n.outputs.first().cloned().unwrap_or_default() } else { n.name.clone() };
        let label = label.as_str();
        let out = n.outputs.first().filter(|o| !o.is_empty()).cloned().ok_or_else(|| EngineError::Input("node has no output".into()))?;
        let e = EngineError::Input;
        let rt = |s: &Self, i: usize| -> Result<(ValueId, Vec<usize>)> { s.runtime(input_name(n, i).map_err(EngineError::Input)?).map_err(EngineError::Input) };
        let inp = |i: usize| input_name(n, i).map_err(EngineError::Input);
        match n.op_type.as_str() {
            "Shape" => {
                let dims: Vec<i64> = match self.get(inp(0)?).map_err(e)? {
                    Val::Rt { dims, .. } => dims.iter().map(|&d| d as i64).collect(),
                    Val::Const(c) => c.dims.iter().map(|&d| d as i64).collect(),
                };
                let r = dims.len() as i64;
                let norm = |v: i64| (if v < 0 { v + r } else { v }).clamp(0, r) as usize;
                let start = norm(attr_i(n, "start", 0));
                let end = norm(attr_i(n, "end", r));
                let v = dims[start..end.max(start)].to_vec();
                self.set_const(&out, ConstTensor { dims: vec![v.len()], data: HostData::I64(v) });
            }
            "Identity" | "Dropout" => {
                let v = self.get(inp(0)?).map_err(e)?.clone();
                self.vals.insert(out, v);
            }
            "Cast" => {
                let (id, dims) = rt(self, 0)?;
                if !matches!(attr_i(n, "to", 1), 1) {
                    return Err(EngineError::Input("only casts to float are supported on computed tensors".into()));
                }
                self.set_rt(&out, id, dims)?;
            }
            "Conv" => self.conv(n, label, &out)?,
            "Gemm" | "MatMul" => self.gemm(n, label, &out)?,
            "BatchNormalization" => self.batch_norm(n, label, &out)?,
            "Relu" | "Sigmoid" | "LeakyRelu" => {
                let act = match n.op_type.as_str() {
                    "Relu" => Activation::Relu,
                    "Sigmoid" => Activation::Sigmoid,
                    _ => Activation::LeakyRelu(attr_f(n, "alpha", 0.01)),
                };
                let (id, dims) = rt(self, 0)?;
                let y = self.push(Op::Activation(act), &[id], label)?;
                self.set_rt(&out, y, dims)?;
            }
            "Add" | "Sub" | "Mul" | "Div" => {
                let (a, da) = rt(self, 0)?;
                let (b, db) = rt(self, 1)?;
                let dims = broadcast_dims(&da, &db).map_err(e)?;
                checked_numel(&dims).map_err(e)?;
                if dims.len() > 4 {
                    return Err(EngineError::Input(format!("broadcast of rank {} (at most 4)", dims.len())));
                }
                // Right-align both operands in 4-D so numpy broadcasting holds.
                let pad = |d: &[usize]| {
                    let mut v = vec![1; 4 - d.len()];
                    v.extend_from_slice(d);
                    Shape::new(v[0], v[1], v[2], v[3])
                };
                let av = self.view(a, pad(&da), label)?;
                let bv = self.view(b, pad(&db), label)?;
                let y = self.push(Op::Binary(binary_op(&n.op_type)), &[av, bv], label)?;
                let y = self.view(y, to_shape(&dims), label)?;
                self.set_rt(&out, y, dims)?;
            }
            "MaxPool" | "AveragePool" => {
                let (x, dims) = rt(self, 0)?;
                let k = attr_ints(n, "kernel_shape").ok_or_else(|| e("no kernel_shape".into()))?;
                let k = spatial_list(&k, 2, "kernel_shape", 1).map_err(e)?;
                let s = spatial_list(&attr_ints(n, "strides").unwrap_or(vec![1, 1]), 2, "strides", 1).map_err(e)?;
                let p = spatial_list(&attr_ints(n, "pads").unwrap_or(vec![0, 0, 0, 0]), 4, "pads", 0).map_err(e)?;
                if dims.len() != 4 || p[0] != p[2] || p[1] != p[3] {
                    return Err(e(format!("only 2-D pooling of NCHW with symmetric pads is supported (input {dims:?}, pads {p:?})")));
                }
                if attr_i(n, "ceil_mode", 0) != 0 || attr_ints(n, "dilations").is_some_and(|d| d.iter().any(|&v| v != 1)) {
                    return Err(e("ceil_mode and dilations are not supported".into()));
                }
                check_auto_pad(n)?;
                let (kernel, stride, padding) = ((k[0], k[1]), (s[0], s[1]), (p[0], p[1]));
                let op = if n.op_type == "MaxPool" {
                    Op::MaxPool { kernel, stride, padding }
                } else {
                    Op::AvgPool { kernel, stride, padding, count_include_pad: attr_i(n, "count_include_pad", 0) != 0 }
                };
                let y = self.push(op, &[x], label)?;
                let s = self.g.shape(y);
                self.set_rt(&out, y, vec![s.n, s.c, s.h, s.w])?;
            }
            "GlobalAveragePool" | "ReduceMean" => {
                let (x, dims) = rt(self, 0)?;
                let mut keep = true;
                if dims.len() != 4 {
                    return Err(e(format!("{} of a rank-{} input: only NCHW is supported", n.op_type, dims.len())));
                }
                if n.op_type == "ReduceMean" {
                    let axes = attr_ints(n, "axes").or_else(|| n.inputs.get(1).and_then(|a| self.constant(a).ok()).map(|c| c.as_i64())).unwrap_or_default();
                    let mut axes: Vec<usize> = axes.iter().map(|&a| axis(a, dims.len())).collect::<std::result::Result<_, _>>().map_err(e)?;
                    axes.sort_unstable();
                    if dims.len() != 4 || axes != [2, 3] {
                        return Err(e(format!("ReduceMean over axes {axes:?} of rank {}: only the spatial mean of NCHW is supported", dims.len())));
                    }
                    keep = attr_i(n, "keepdims", 1) != 0;
                }
                let y = self.push(Op::GlobalAvgPool, &[x], label)?;
                let d = if keep { vec![dims[0], dims[1], 1, 1] } else { vec![dims[0], dims[1]] };
                let y = self.view(y, to_shape(&d), label)?;
                self.set_rt(&out, y, d)?;
            }
            "Reshape" | "Flatten" | "Squeeze" | "Unsqueeze" => {
                let (x, dims) = rt(self, 0)?;
                let new_dims = match n.op_type.as_str() {
                    "Reshape" => {
                        let mut target = self.constant(inp(1)?).map_err(e)?.as_i64();
                        // A reshape that hard-codes the exported batch follows the
                        // chosen one: either its first dim is that batch, or (as in
                        // ShuffleNet's `reshape(b*c/2, 2, h*w)`) the batch is folded
                        // into the first dim and only the element count is off by
                        // exactly b / exported_b.
                        if let (Some(b), Some(eb)) = (self.opts.batch, self.exported_batch) {
                            // In i128: a crafted target must not overflow the arithmetic.
                            let numel: i128 = dims.iter().map(|&d| d as i128).product();
                            let target_numel = target.iter().try_fold(1i128, |a, &t| a.checked_mul(t as i128)).unwrap_or(0);
                            let (b, eb) = (b as i128, eb as i128);
                            if b != eb && target.first().map(|&t| t as i128) == Some(eb) && dims.first().map(|&d| d as i128) == Some(b) {
                                target[0] = b as i64;
                            } else if let Some(t0) = target.first().map(|&t| t as i128).filter(|_| b != eb && target_numel > 0 && eb > 0 && numel * eb == target_numel * b) {
                                if (t0 * b) % eb == 0 {
                                    target[0] = i64::try_from(t0 * b / eb).map_err(|_| e(format!("reshape target {target:?} overflows at batch {b}")))?;
                                }
                            }
                        }
                        reshape_dims(&dims, &target, attr_i(n, "allowzero", 0) != 0).map_err(e)?
                    }
                    "Flatten" => {
                        let a = axis(attr_i(n, "axis", 1), dims.len() + 1).map_err(e)?;
                        vec![dims[..a].iter().product(), dims[a..].iter().product()]
                    }
                    op => {
                        let axes = attr_ints(n, "axes").or_else(|| n.inputs.get(1).and_then(|a| self.constant(a).ok()).map(|c| c.as_i64())).unwrap_or_default();
                        squeeze_dims(op, &dims, &axes).map_err(e)?
                    }
                };
                let y = self.view(x, to_shape(&new_dims), label)?;
                self.set_rt(&out, y, new_dims)?;
            }
            "Transpose" => {
                let (x, dims) = rt(self, 0)?;
                let perm: Vec<usize> = attr_ints(n, "perm").map_or_else(|| (0..dims.len()).rev().collect(), |p| p.iter().map(|&a| a as usize).collect());
                let out_dims: Vec<usize> = perm.iter().map(|&p| dims.get(p).copied().unwrap_or(0)).collect();
                let y = if perm.iter().enumerate().all(|(i, &p)| i == p) {
                    x
                } else {
                    let flat = self.view(x, to_shape(&dims), label)?;
                    self.push(Op::Permute { dims: dims.clone(), perm, shape: to_shape(&out_dims) }, &[flat], label)?
                };
                self.set_rt(&out, y, out_dims)?;
            }
            "Concat" => {
                let parts: Vec<(ValueId, Vec<usize>)> = n.inputs.iter().filter(|i| !i.is_empty()).map(|i| self.runtime(i).map_err(EngineError::Input)).collect::<Result<_>>()?;
                let dims_of: Vec<&[usize]> = parts.iter().map(|p| p.1.as_slice()).collect();
                let (ax, dims) = concat_dims(&dims_of, attr_i(n, "axis", 0)).map_err(e)?;
                let outer: usize = dims[..ax].iter().product();
                let inner: usize = dims[ax + 1..].iter().product();
                let mut ids = Vec::new();
                for (id, d) in &parts {
                    ids.push(self.view(*id, Shape::new(outer, d[ax], 1, inner), label)?);
                }
                let y = self.push(Op::Concat, &ids, label)?;
                let y = self.view(y, to_shape(&dims), label)?;
                self.set_rt(&out, y, dims)?;
            }
            "Split" => {
                let (x, dims) = rt(self, 0)?;
                let ax = axis(attr_i(n, "axis", 0), dims.len()).map_err(e)?;
                let sizes: Vec<usize> = match attr_ints(n, "split").or_else(|| n.inputs.get(1).filter(|s| !s.is_empty()).and_then(|s| self.constant(s).ok()).map(|c| c.as_i64())) {
                    Some(v) => v.iter().map(|&s| usize::try_from(s).map_err(|_| e(format!("negative split size {s} in {v:?}")))).collect::<Result<_>>()?,
                    None => vec![dims[ax] / n.outputs.len(); n.outputs.len()],
                };
                let total = sizes.iter().try_fold(0usize, |a, &s| a.checked_add(s));
                if total != Some(dims[ax]) || sizes.len() != n.outputs.len() {
                    return Err(e(format!("split sizes {sizes:?} do not cover axis of {}", dims[ax])));
                }
                let mut start = 0;
                for (name, len) in n.outputs.iter().zip(sizes) {
                    let (y, d) = self.narrow(x, &dims, ax, start, len, label)?;
                    self.set_rt(name, y, d)?;
                    start += len;
                }
            }
            "Slice" => {
                let (x, dims) = rt(self, 0)?;
                let cst = |s: &Self, i: usize| n.inputs.get(i).filter(|s| !s.is_empty()).map(|name| s.constant(name).map(|c| c.as_i64()).map_err(EngineError::Input)).transpose();
                let (starts, ends) = (cst(self, 1)?.unwrap_or_default(), cst(self, 2)?.unwrap_or_default());
                let axes = cst(self, 3)?.unwrap_or_else(|| (0..starts.len() as i64).collect());
                let steps = cst(self, 4)?.unwrap_or_else(|| vec![1; starts.len()]);
                if ends.len() != starts.len() || axes.len() != starts.len() || steps.len() != starts.len() {
                    return Err(e(format!("starts {starts:?}, ends {ends:?}, axes {axes:?} and steps {steps:?} must have the same length")));
                }
                let (mut cur, mut cur_dims) = (x, dims);
                for k in 0..starts.len() {
                    if steps[k] != 1 {
                        return Err(e(format!("slice step {} (only 1 is supported)", steps[k])));
                    }
                    let ax = axis(axes[k], cur_dims.len()).map_err(e)?;
                    let len = cur_dims[ax] as i64;
                    let clampi = |v: i64| if v < 0 { v.saturating_add(len).max(0) } else { v.min(len) };
                    let (s, t) = (clampi(starts[k]), clampi(ends[k]));
                    if t <= s {
                        return Err(e("empty slice".into()));
                    }
                    let (y, d) = self.narrow(cur, &cur_dims, ax, s as usize, (t - s) as usize, label)?;
                    (cur, cur_dims) = (y, d);
                }
                self.set_rt(&out, cur, cur_dims)?;
            }
            "Gather" => {
                let (x, dims) = rt(self, 0)?;
                let idx = self.constant(inp(1)?).map_err(e)?.clone();
                let ax = axis(attr_i(n, "axis", 0), dims.len()).map_err(e)?;
                let vals = idx.as_i64();
                if !idx.dims.is_empty() || vals.len() != 1 {
                    return Err(e("gathering a computed tensor needs a scalar constant index".into()));
                }
                let len = dims[ax] as i64;
                let i = if vals[0] < 0 { vals[0] + len } else { vals[0] };
                if i < 0 || i >= len {
                    return Err(e(format!("index {} out of range {len}", vals[0])));
                }
                let (y, mut d) = self.narrow(x, &dims, ax, i as usize, 1, label)?;
                d.remove(ax);
                let y = self.view(y, to_shape(&d), label)?;
                self.set_rt(&out, y, d)?;
            }
            "Softmax" => {
                let (x, dims) = rt(self, 0)?;
                let a = axis(attr_i(n, "axis", if self.model.structure.opset >= 13 { -1 } else { 1 }), dims.len()).map_err(e)?;
                // Before opset 13 softmax runs over the flattened dims from `axis` on.
                let (outer, len, inner) = if self.model.structure.opset < 13 {
                    (dims[..a].iter().product(), dims[a..].iter().product(), 1)
                } else {
                    (dims[..a].iter().product::<usize>(), dims[a], dims[a + 1..].iter().product())
                };
                let v = self.view(x, Shape::new(outer, len, 1, inner), label)?;
                let y = self.push(Op::SoftmaxChannels, &[v], label)?;
                let y = self.view(y, to_shape(&dims), label)?;
                self.set_rt(&out, y, dims)?;
            }
            "Resize" | "Upsample" => {
                let (x, dims) = rt(self, 0)?;
                if attr_s(n, "mode").as_deref().unwrap_or("nearest") != "nearest" {
                    return Err(e(format!("mode `{}` (only nearest is supported)", attr_s(n, "mode").unwrap_or_default())));
                }
                let ctm = attr_s(n, "coordinate_transformation_mode").unwrap_or_else(|| "half_pixel".into());
                let consts: Vec<Option<ConstTensor>> = n.inputs.iter().skip(1).map(|s| if s.is_empty() { None } else { self.constant(s).ok().cloned() }).collect();
                // Resize-11+: (roi, scales, sizes); Upsample: (scales).
                let scales: Option<Vec<f32>> = if n.op_type == "Upsample" { consts.first().cloned().flatten().map(|c| c.as_f32()) } else { consts.get(1).cloned().flatten().filter(|c| c.numel() > 0).map(|c| c.as_f32()) };
                let sizes: Option<Vec<i64>> = consts.get(2).cloned().flatten().map(|c| c.as_i64());
                let factors: Vec<f32> = match (scales, sizes) {
                    (Some(s), _) => s,
                    (None, Some(sz)) => sz.iter().zip(&dims).map(|(&o, &i)| o as f32 / i as f32).collect(),
                    _ => return Err(e("needs constant scales or sizes".into())),
                };
                let spatial_ok = |f: f32| f.is_finite() && f.fract() == 0.0 && f >= 1.0 && f <= MAX_SPATIAL as f32;
                if dims.len() != 4 || factors.len() != 4 || factors[0] != 1.0 || factors[1] != 1.0 || !spatial_ok(factors[2]) || !spatial_ok(factors[3]) {
                    return Err(e(format!("scales {factors:?} on input {dims:?}: only integer spatial upsampling (1..={MAX_SPATIAL}) of NCHW is supported")));
                }
                let up = [dims[0], dims[1], dims[2].saturating_mul(factors[2] as usize), dims[3].saturating_mul(factors[3] as usize)];
                checked_numel(&up).map_err(e)?;
                // For integer factors, floor(asymmetric) and half-pixel rounding pick the same source pixel.
                if !matches!(ctm.as_str(), "asymmetric" | "half_pixel" | "pytorch_half_pixel") {
                    return Err(e(format!("coordinate_transformation_mode `{ctm}` is not supported")));
                }
                let y = self.push(Op::Upsample { scale_h: factors[2] as usize, scale_w: factors[3] as usize }, &[x], label)?;
                let s = self.g.shape(y);
                self.set_rt(&out, y, vec![s.n, s.c, s.h, s.w])?;
            }
            other => {
                if self.fold_only(other) {
                    return Err(e(format!("{other} on computed tensors is not supported (only on constants)")));
                }
                return Err(e(format!("operator {other} is not supported")));
            }
        }
        Ok(())
    }

    fn fold_only(&self, op: &str) -> bool {
        matches!(op, "Constant" | "Range" | "ConstantOfShape")
    }

    /// `len` entries from `start` along axis `ax` (a channel slice of a view).
    fn narrow(&mut self, x: ValueId, dims: &[usize], ax: usize, start: usize, len: usize, label: &str) -> Result<(ValueId, Vec<usize>)> {
        let outer: usize = dims[..ax].iter().product();
        let inner: usize = dims[ax + 1..].iter().product();
        let v = self.view(x, Shape::new(outer, dims[ax], 1, inner), label)?;
        let y = if start == 0 && len == dims[ax] { v } else { self.push(Op::SliceChannels { start, len }, &[v], label)? };
        let mut d = dims.to_vec();
        d[ax] = len;
        let y = self.view(y, to_shape(&d), label)?;
        Ok((y, d))
    }

    fn conv(&mut self, n: &NodeProto, label: &str, out: &str) -> Result<()> {
        let e = EngineError::Input;
        let inp = |i: usize| input_name(n, i).map_err(EngineError::Input);
        let (x, dims) = self.runtime(inp(0)?).map_err(e)?;
        let w = self.constant(inp(1)?).map_err(e)?.clone();
        let b = match n.inputs.get(2).filter(|s| !s.is_empty()) {
            Some(name) => Some(Arc::new(self.constant(name).map_err(e)?.as_f32())),
            None => None,
        };
        if w.dims.len() != 4 || dims.len() != 4 {
            return Err(e(format!("only 2-D convolution is supported (input {dims:?}, weight `{}` dims {:?})", n.inputs[1], w.dims)));
        }
        if w.dims.contains(&0) || w.dims[2] as i64 > MAX_SPATIAL || w.dims[3] as i64 > MAX_SPATIAL {
            return Err(e(format!("weight `{}` dims {:?}: every dim must be >= 1 and the kernel at most {MAX_SPATIAL}", n.inputs[1], w.dims)));
        }
        check_auto_pad(n)?;
        let groups = spatial(attr_i(n, "group", 1), "group", 1).map_err(e)?;
        let s = spatial_list(&attr_ints(n, "strides").unwrap_or(vec![1, 1]), 2, "strides", 1).map_err(e)?;
        let d = spatial_list(&attr_ints(n, "dilations").unwrap_or(vec![1, 1]), 2, "dilations", 1).map_err(e)?;
        let p = spatial_list(&attr_ints(n, "pads").unwrap_or(vec![0, 0, 0, 0]), 4, "pads", 0).map_err(e)?;
        let conv = Conv2d {
            weight: Arc::new(w.as_f32()),
            bias: b,
            out_channels: w.dims[0],
            kernel: (w.dims[2], w.dims[3]),
            stride: (s[0], s[1]),
            padding: (p[0], p[1], p[2], p[3]),
            dilation: (d[0], d[1]),
            groups,
            activation: Activation::None,
        };
        let y = self.push(Op::Conv2d(conv), &[x], label)?;
        let sh = self.g.shape(y);
        self.set_rt(out, y, vec![sh.n, sh.c, sh.h, sh.w])?;
        Ok(())
    }

    /// Gemm / MatMul with a constant right-hand side as a 1x1 convolution.
    fn gemm(&mut self, n: &NodeProto, label: &str, out: &str) -> Result<()> {
        let e = EngineError::Input;
        let inp = |i: usize| input_name(n, i).map_err(EngineError::Input);
        let (a, dims) = self.runtime(inp(0)?).map_err(e)?;
        let bmat = self.constant(inp(1)?).map_err(e)?.clone();
        if bmat.numel() != bmat.values() {
            return Err(e(format!("B `{}` holds {} values, its dims {:?} need {}", n.inputs[1], bmat.values(), bmat.dims, bmat.numel())));
        }
        if dims.len() != 2 || bmat.dims.len() != 2 || attr_i(n, "transA", 0) != 0 {
            return Err(e(format!("only 2-D A x constant B is supported (A {dims:?}, B {:?}, transA {})", bmat.dims, attr_i(n, "transA", 0))));
        }
        let (alpha, beta) = (attr_f(n, "alpha", 1.0), attr_f(n, "beta", 1.0));
        let trans_b = n.op_type == "Gemm" && attr_i(n, "transB", 0) != 0;
        let (k, m) = if trans_b { (bmat.dims[1], bmat.dims[0]) } else { (bmat.dims[0], bmat.dims[1]) };
        if dims[1] != k {
            return Err(e(format!("A {dims:?} does not match B {:?}", bmat.dims)));
        }
        let bv = bmat.as_f32();
        let mut w = vec![0.0f32; m * k];
        for o in 0..m {
            for i in 0..k {
                w[o * k + i] = alpha * if trans_b { bv[o * k + i] } else { bv[i * m + o] };
            }
        }
        let bias = match n.inputs.get(2).filter(|s| !s.is_empty()) {
            Some(name) => {
                let c = self.constant(name).map_err(e)?.as_f32();
                if c.len() != m && c.len() != 1 {
                    return Err(e(format!("bias of {} values for {m} outputs", c.len())));
                }
                Some(Arc::new((0..m).map(|o| beta * c[if c.len() == 1 { 0 } else { o }]).collect()))
            }
            None => None,
        };
        let v = self.view(a, Shape::new(dims[0], k, 1, 1), label)?;
        let conv = Conv2d { weight: Arc::new(w), bias, out_channels: m, kernel: (1, 1), stride: (1, 1), padding: (0, 0, 0, 0), dilation: (1, 1), groups: 1, activation: Activation::None };
        let y = self.push(Op::Conv2d(conv), &[v], label)?;
        let y = self.view(y, to_shape(&[dims[0], m]), label)?;
        self.set_rt(out, y, vec![dims[0], m])?;
        Ok(())
    }

    /// Recorded as it is; the rewrite pass folds it into the conv before it.
    fn batch_norm(&mut self, n: &NodeProto, label: &str, out: &str) -> Result<()> {
        let e = EngineError::Input;
        let (x, dims) = self.runtime(input_name(n, 0).map_err(e)?).map_err(e)?;
        let p: Vec<Arc<Vec<f32>>> =
            (1..5).map(|i| self.constant(input_name(n, i)?).map(|c| Arc::new(c.as_f32()))).collect::<std::result::Result<_, _>>().map_err(e)?;
        if dims.len() < 2 {
            return Err(e(format!("BatchNormalization of a rank-{} input: it needs channels", dims.len())));
        }
        let bn = BatchNorm { gamma: p[0].clone(), beta: p[1].clone(), mean: p[2].clone(), var: p[3].clone(), eps: attr_f(n, "epsilon", 1e-5) };
        // Channels are axis 1 whatever the rank.
        let planar = Shape::new(dims[0], dims[1], dims[2..].iter().product(), 1);
        let xv = self.view(x, planar, label)?;
        let y = self.push(Op::BatchNorm(bn), &[xv], label)?;
        let y = self.view(y, to_shape(&dims), label)?;
        self.set_rt(out, y, dims)?;
        Ok(())
    }
}

fn binary_op(op: &str) -> BinaryOp {
    match op {
        "Add" => BinaryOp::Add,
        "Sub" => BinaryOp::Sub,
        "Mul" => BinaryOp::Mul,
        _ => BinaryOp::Div,
    }
}

fn check_auto_pad(n: &NodeProto) -> Result<()> {
    match attr_s(n, "auto_pad").as_deref() {
        None | Some("NOTSET") | Some("VALID") => Ok(()),
        Some(other) => Err(EngineError::Input(format!("auto_pad `{other}` is not supported; export with explicit pads"))),
    }
}

fn squeeze_dims(op: &str, dims: &[usize], axes: &[i64]) -> std::result::Result<Vec<usize>, String> {
    if op == "Unsqueeze" {
        let r = dims.len() + axes.len();
        let mut ax: Vec<usize> = axes.iter().map(|&a| axis(a, r)).collect::<std::result::Result<_, _>>()?;
        ax.sort_unstable();
        if ax.windows(2).any(|w| w[0] == w[1]) {
            return Err(format!("Unsqueeze axes {axes:?} repeat an axis"));
        }
        let mut out = dims.to_vec();
        for a in ax {
            out.insert(a, 1);
        }
        Ok(out)
    } else {
        let ax: Vec<usize> = axes.iter().map(|&a| axis(a, dims.len())).collect::<std::result::Result<_, _>>()?;
        Ok(dims.iter().enumerate().filter(|(i, d)| if ax.is_empty() { **d != 1 } else { !ax.contains(i) }).map(|(_, d)| *d).collect())
    }
}

fn reshape_dims(dims: &[usize], target: &[i64], allowzero: bool) -> std::result::Result<Vec<usize>, String> {
    let numel = checked_numel(dims)?;
    let mut out = Vec::with_capacity(target.len());
    let mut infer = None;
    for (i, &t) in target.iter().enumerate() {
        match t {
            -1 if infer.is_none() => {
                infer = Some(i);
                out.push(1);
            }
            0 if !allowzero => out.push(*dims.get(i).ok_or_else(|| format!("0 at axis {i} beyond input rank {}", dims.len()))?),
            t if t >= 0 => out.push(usize::try_from(t).map_err(|_| format!("reshape target {t} does not fit in memory"))?),
            t => return Err(format!("bad reshape target {t} in {target:?}")),
        }
    }
    let known = out.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).ok_or_else(|| format!("reshape target {target:?} overflows"))?;
    if let Some(i) = infer {
        if known == 0 || !numel.is_multiple_of(known) {
            return Err(format!("cannot reshape {dims:?} to {target:?}"));
        }
        out[i] = numel / known;
    }
    if out.iter().try_fold(1usize, |a, &d| a.checked_mul(d)) != Some(numel) {
        return Err(format!("cannot reshape {dims:?} ({numel} values) to {target:?}"));
    }
    Ok(out)
}
