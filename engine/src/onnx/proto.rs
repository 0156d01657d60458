//! A protobuf wire-format reader for the parts of `onnx.proto` the engine
//! needs (ModelProto, GraphProto, NodeProto, AttributeProto, TensorProto,
//! ValueInfoProto). Hand-written: five message types do not justify a code
//! generator, and every malformed byte becomes an error that says which
//! message and field broke, never a panic.
//!
//! Field numbers follow onnx/onnx.proto (IR version 10).

use std::fmt;

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq)]
pub struct ProtoError {
    pub context: String,
    pub reason: String,
}

impl fmt::Display for ProtoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.context, self.reason)
    }
}

type Result<T> = std::result::Result<T, ProtoError>;

fn err<T>(context: &str, reason: impl Into<String>) -> Result<T> {
    Err(ProtoError { context: context.to_string(), reason: reason.into() })
}

/// One field of a message as it appears on the wire.
enum Value<'a> {
    Varint(u64),
    Fixed64(u64),
    Bytes(&'a [u8]),
    Fixed32(u32),
}

struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    context: &'static str,
}

impl<'a> Reader<'a> {
    fn new(buf: &'a [u8], context: &'static str) -> Self {
        Self { buf, pos: 0, context }
    }

    fn varint(&mut self) -> Result<u64> {
        let mut out = 0u64;
        for shift in (0..64).step_by(7) {
            let Some(&b) = self.buf.get(self.pos) else { return err(self.context, format!("truncated varint at byte {}", self.pos)) };
            self.pos += 1;
            out |= ((b & 0x7f) as u64) << shift;
            if b & 0x80 == 0 {
                return Ok(out);
            }
        }
        err(self.context, format!("varint longer than 10 bytes at byte {}", self.pos))
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        if self.buf.len() - self.pos < n {
            return err(self.context, format!("field of {n} bytes at byte {} runs past the end ({} bytes)", self.pos, self.buf.len()));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    /// The next (field number, value), or None at the end.
    fn field(&mut self) -> Result<Option<(u32, Value<'a>)>> {
        if self.pos >= self.buf.len() {
            return Ok(None);
        }
        let key = self.varint()?;
        let number = (key >> 3) as u32;
        let value = match key & 7 {
            0 => Value::Varint(self.varint()?),
            1 => Value::Fixed64(u64::from_le_bytes(self.take(8)?.try_into().unwrap_or([0; 8]))),
            2 => {
                let len = self.varint()?;
                let len = usize::try_from(len).map_err(|_| ProtoError { context: self.context.into(), reason: "length overflow".into() })?;
                Value::Bytes(self.take(len)?)
            }
            5 => Value::Fixed32(u32::from_le_bytes(self.take(4)?.try_into().unwrap_or([0; 4]))),
            w => return err(self.context, format!("field {number} has unsupported wire type {w}")),
        };
        Ok(Some((number, value)))
    }
}

fn as_bytes<'a>(v: Value<'a>, ctx: &str, field: &str) -> Result<&'a [u8]> {
    match v {
        Value::Bytes(b) => Ok(b),
        _ => err(ctx, format!("{field} is not length-delimited")),
    }
}

fn as_string(v: Value<'_>, ctx: &str, field: &str) -> Result<String> {
    let b = as_bytes(v, ctx, field)?;
    String::from_utf8(b.to_vec()).or_else(|_| err(ctx, format!("{field} is not UTF-8")))
}

fn as_varint(v: Value<'_>, ctx: &str, field: &str) -> Result<u64> {
    match v {
        Value::Varint(x) => Ok(x),
        _ => err(ctx, format!("{field} is not a varint")),
    }
}

/// Repeated int64: packed (length-delimited varints) or one varint per field.
fn push_ints(out: &mut Vec<i64>, v: Value<'_>, ctx: &'static str) -> Result<()> {
    match v {
        Value::Varint(x) => out.push(x as i64),
        Value::Bytes(b) => {
            let mut r = Reader::new(b, ctx);
            while r.pos < b.len() {
                out.push(r.varint()? as i64);
            }
        }
        _ => return err(ctx, "repeated int has wrong wire type"),
    }
    Ok(())
}

/// Repeated float: packed (little-endian f32s) or one fixed32 per field.
fn push_floats(out: &mut Vec<f32>, v: Value<'_>, ctx: &str) -> Result<()> {
    match v {
        Value::Fixed32(x) => out.push(f32::from_bits(x)),
        Value::Bytes(b) => {
            if b.len() % 4 != 0 {
                return err(ctx, format!("packed floats of {} bytes", b.len()));
            }
            out.extend(b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])));
        }
        _ => return err(ctx, "repeated float has wrong wire type"),
    }
    Ok(())
}

#[derive(Debug, Default, Clone)]
pub struct ModelProto {
    pub ir_version: i64,
    pub producer_name: String,
    /// (domain, version); the default domain is "".
    pub opset_import: Vec<(String, i64)>,
    pub graph: GraphProto,
}

#[derive(Debug, Default, Clone)]
pub struct GraphProto {
    pub name: String,
    pub nodes: Vec<NodeProto>,
    pub initializers: Vec<TensorProto>,
    pub inputs: Vec<ValueInfo>,
    pub outputs: Vec<ValueInfo>,
}

#[derive(Debug, Default, Clone, Serialize, Deserialize)]
pub struct NodeProto {
    pub name: String,
    pub op_type: String,
    pub domain: String,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    pub attributes: Vec<Attribute>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum AttrValue {
    Float(f32),
    Int(i64),
    String(Vec<u8>),
    Tensor(TensorProto),
    Floats(Vec<f32>),
    Ints(Vec<i64>),
    /// Graphs, sparse tensors, type protos and string lists: kept only by
    /// kind so that an operator that needs them can name what is unsupported.
    Other(String),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attribute {
    pub name: String,
    pub value: AttrValue,
}

/// ONNX TensorProto.DataType values the engine reads.
pub mod dtype {
    pub const FLOAT: i32 = 1;
    pub const UINT8: i32 = 2;
    pub const INT8: i32 = 3;
    pub const INT32: i32 = 6;
    pub const INT64: i32 = 7;
    pub const BOOL: i32 = 9;
    pub const FLOAT16: i32 = 10;
    pub const DOUBLE: i32 = 11;
}

#[derive(Debug, Default, Clone, PartialEq, Serialize, Deserialize)]
pub struct TensorProto {
    pub name: String,
    pub dims: Vec<i64>,
    pub data_type: i32,
    pub raw_data: Vec<u8>,
    pub float_data: Vec<f32>,
    pub int32_data: Vec<i64>,
    pub int64_data: Vec<i64>,
    pub double_data: Vec<f64>,
    /// `location`, `offset`, `length` entries when the data lives in a file.
    pub external_data: Vec<(String, String)>,
    /// 1 = EXTERNAL.
    pub data_location: i32,
}

#[derive(Debug, Default, Clone, Serialize, Deserialize)]
pub struct ValueInfo {
    pub name: String,
    pub elem_type: i32,
    /// Known sizes; `None` for a symbolic or missing dimension.
    pub dims: Vec<Option<i64>>,
}

impl ModelProto {
    pub fn decode(buf: &[u8]) -> Result<Self> {
        const CTX: &str = "ModelProto";
        let mut m = ModelProto::default();
        let mut r = Reader::new(buf, CTX);
        while let Some((n, v)) = r.field()? {
            match n {
                1 => m.ir_version = as_varint(v, CTX, "ir_version")? as i64,
                2 => m.producer_name = as_string(v, CTX, "producer_name")?,
                7 => m.graph = GraphProto::decode(as_bytes(v, CTX, "graph")?)?,
                8 => {
                    let b = as_bytes(v, CTX, "opset_import")?;
                    let mut r = Reader::new(b, "OperatorSetIdProto");
                    let (mut domain, mut version) = (String::new(), 0);
                    while let Some((n, v)) = r.field()? {
                        match n {
                            1 => domain = as_string(v, "OperatorSetIdProto", "domain")?,
                            2 => version = as_varint(v, "OperatorSetIdProto", "version")? as i64,
                            _ => {}
                        }
                    }
                    m.opset_import.push((domain, version));
                }
                _ => {}
            }
        }
        Ok(m)
    }
}

impl GraphProto {
    pub fn decode(buf: &[u8]) -> Result<Self> {
        const CTX: &str = "GraphProto";
        let mut g = GraphProto::default();
        let mut r = Reader::new(buf, CTX);
        while let Some((n, v)) = r.field()? {
            match n {
                1 => g.nodes.push(NodeProto::decode(as_bytes(v, CTX, "node")?)?),
                2 => g.name = as_string(v, CTX, "name")?,
                5 => g.initializers.push(TensorProto::decode(as_bytes(v, CTX, "initializer")?)?),
                11 => g.inputs.push(ValueInfo::decode(as_bytes(v, CTX, "input")?)?),
                12 => g.outputs.push(ValueInfo::decode(as_bytes(v, CTX, "output")?)?),
                _ => {}
            }
        }
        Ok(g)
    }
}

impl NodeProto {
    pub fn decode(buf: &[u8]) -> Result<Self> {
        const CTX: &str = "NodeProto";
        let mut node = NodeProto::default();
        let mut r = Reader::new(buf, CTX);
        while let Some((n, v)) = r.field()? {
            match n {
                1 => node.inputs.push(as_string(v, CTX, "input")?),
                2 => node.outputs.push(as_string(v, CTX, "output")?),
                3 => node.name = as_string(v, CTX, "name")?,
                4 => node.op_type = as_string(v, CTX, "op_type")?,
                5 => node.attributes.push(Attribute::decode(as_bytes(v, CTX, "attribute")?)?),
                7 => node.domain = as_string(v, CTX, "domain")?,
                _ => {}
            }
        }
        Ok(node)
    }

    pub fn attr(&self, name: &str) -> Option<&AttrValue> {
        self.attributes.iter().find(|a| a.name == name).map(|a| &a.value)
    }
}

impl Attribute {
    pub fn decode(buf: &[u8]) -> Result<Self> {
        const CTX: &str = "AttributeProto";
        let mut name = String::new();
        let mut kind = 0u64;
        let (mut f, mut i, mut s, mut t) = (None, None, None, None);
        let (mut floats, mut ints) = (Vec::new(), Vec::new());
        let mut r = Reader::new(buf, CTX);
        while let Some((n, v)) = r.field()? {
            match n {
                1 => name = as_string(v, CTX, "name")?,
                2 => match v {
                    Value::Fixed32(x) => f = Some(f32::from_bits(x)),
                    _ => return err(CTX, "f is not a fixed32"),
                },
                3 => i = Some(as_varint(v, CTX, "i")? as i64),
                4 => s = Some(as_bytes(v, CTX, "s")?.to_vec()),
                5 => t = Some(TensorProto::decode(as_bytes(v, CTX, "t")?)?),
                7 => push_floats(&mut floats, v, CTX)?,
                8 => push_ints(&mut ints, v, CTX)?,
                20 => kind = as_varint(v, CTX, "type")?,
                _ => {}
            }
        }
        let missing = |what: &str| ProtoError { context: CTX.into(), reason: format!("attribute `{name}` of type {what} has no value") };
        let value = match kind {
            1 => AttrValue::Float(f.ok_or_else(|| missing("FLOAT"))?),
            2 => AttrValue::Int(i.ok_or_else(|| missing("INT"))?),
            3 => AttrValue::String(s.ok_or_else(|| missing("STRING"))?),
            4 => AttrValue::Tensor(t.ok_or_else(|| missing("TENSOR"))?),
            6 => AttrValue::Floats(floats),
            7 => AttrValue::Ints(ints),
            5 => AttrValue::Other(String::from("GRAPH")),
            8 => AttrValue::Other(String::from("STRINGS")),
            9 => AttrValue::Other(String::from("TENSORS")),
            10 => AttrValue::Other(String::from("GRAPHS")),
            11 | 12 => AttrValue::Other(String::from("SPARSE_TENSOR")),
            13 | 14 => AttrValue::Other(String::from("TYPE_PROTO")),
            other => return err(CTX, format!("attribute `{name}` has unknown type {other}")),
        };
        Ok(Attribute { name, value })
    }
}

impl TensorProto {
    pub fn decode(buf: &[u8]) -> Result<Self> {
        const CTX: &str = "TensorProto";
        let mut t = TensorProto::default();
        let mut r = Reader::new(buf, CTX);
        while let Some((n, v)) = r.field()? {
            match n {
                1 => push_ints(&mut t.dims, v, CTX)?,
                2 => t.data_type = as_varint(v, CTX, "data_type")? as i32,
                4 => push_floats(&mut t.float_data, v, CTX)?,
                5 => push_ints(&mut t.int32_data, v, CTX)?,
                7 => push_ints(&mut t.int64_data, v, CTX)?,
                8 => t.name = as_string(v, CTX, "name")?,
                9 => t.raw_data = as_bytes(v, CTX, "raw_data")?.to_vec(),
                10 => match v {
                    Value::Fixed64(x) => t.double_data.push(f64::from_bits(x)),
                    Value::Bytes(b) if b.len() % 8 == 0 => {
                        t.double_data.extend(b.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))))
                    }
                    _ => return err(CTX, "double_data has wrong wire type"),
                },
                13 => {
                    let b = as_bytes(v, CTX, "external_data")?;
                    let mut r = Reader::new(b, "StringStringEntryProto");
                    let (mut key, mut value) = (String::new(), String::new());
                    while let Some((n, v)) = r.field()? {
                        match n {
                            1 => key = as_string(v, "StringStringEntryProto", "key")?,
                            2 => value = as_string(v, "StringStringEntryProto", "value")?,
                            _ => {}
                        }
                    }
                    t.external_data.push((key, value));
                }
                14 => t.data_location = as_varint(v, CTX, "data_location")? as i32,
                _ => {}
            }
        }
        Ok(t)
    }
}

impl ValueInfo {
    pub fn decode(buf: &[u8]) -> Result<Self> {
        const CTX: &str = "ValueInfoProto";
        let mut info = ValueInfo::default();
        let mut r = Reader::new(buf, CTX);
        while let Some((n, v)) = r.field()? {
            match n {
                1 => info.name = as_string(v, CTX, "name")?,
                2 => {
                    // TypeProto.tensor_type (1) -> elem_type (1), shape (2) -> dim (1) -> dim_value (1)
                    let mut tr = Reader::new(as_bytes(v, CTX, "type")?, "TypeProto");
                    while let Some((n, v)) = tr.field()? {
                        if n != 1 {
                            continue;
                        }
                        let mut tt = Reader::new(as_bytes(v, "TypeProto", "tensor_type")?, "TypeProto.Tensor");
                        while let Some((n, v)) = tt.field()? {
                            match n {
                                1 => info.elem_type = as_varint(v, "TypeProto.Tensor", "elem_type")? as i32,
                                2 => {
                                    let mut sr = Reader::new(as_bytes(v, "TypeProto.Tensor", "shape")?, "TensorShapeProto");
                                    while let Some((n, v)) = sr.field()? {
                                        if n != 1 {
                                            continue;
                                        }
                                        let mut dr = Reader::new(as_bytes(v, "TensorShapeProto", "dim")?, "Dimension");
                                        let mut dim = None;
                                        while let Some((n, v)) = dr.field()? {
                                            if n == 1 {
                                                dim = Some(as_varint(v, "Dimension", "dim_value")? as i64);
                                            }
                                        }
                                        info.dims.push(dim);
                                    }
                                }
                                _ => {}
                            }
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(info)
    }
}

/// The writing side of the wire format, as small as a hand-built model
/// needs (tests and tools that make ONNX files field by field).
pub mod wire {
    /// A base-128 varint.
    pub fn varint(mut v: u64, out: &mut Vec<u8>) {
        loop {
            let b = (v & 0x7f) as u8;
            v >>= 7;
            if v == 0 {
                out.push(b);
                return;
            }
            out.push(b | 0x80);
        }
    }

    /// A length-delimited field (wire type 2): bytes, strings, messages.
    pub fn bytes_field(num: u64, payload: &[u8], out: &mut Vec<u8>) {
        varint((num << 3) | 2, out);
        varint(payload.len() as u64, out);
        out.extend_from_slice(payload);
    }

    /// A varint field (wire type 0); negative values as two's complement, as protobuf's int64.
    pub fn int_field(num: u64, v: i64, out: &mut Vec<u8>) {
        varint(num << 3, out);
        varint(v as u64, out);
    }
}

#[cfg(test)]
mod tests {
    use super::wire::{bytes_field, varint};
    use super::*;

    fn field_bytes(num: u32, payload: &[u8], out: &mut Vec<u8>) {
        bytes_field(num as u64, payload, out);
    }

    #[test]
    fn decodes_a_hand_encoded_node_with_attributes() {
        let mut attr = Vec::new();
        field_bytes(1, b"kernel_shape", &mut attr);
        let mut packed = Vec::new();
        varint(3, &mut packed);
        varint(300, &mut packed);
        field_bytes(8, &packed, &mut attr);
        varint(20 << 3, &mut attr);
        varint(7, &mut attr); // INTS
        let mut node = Vec::new();
        field_bytes(1, b"x", &mut node);
        field_bytes(1, b"w", &mut node);
        field_bytes(2, b"y", &mut node);
        field_bytes(4, b"Conv", &mut node);
        field_bytes(5, &attr, &mut node);
        let n = NodeProto::decode(&node).unwrap();
        assert_eq!(n.op_type, "Conv");
        assert_eq!(n.inputs, ["x", "w"]);
        assert_eq!(n.outputs, ["y"]);
        assert_eq!(n.attr("kernel_shape"), Some(&AttrValue::Ints(vec![3, 300])));
    }

    #[test]
    fn truncation_is_an_error_naming_the_message() {
        let mut node = Vec::new();
        field_bytes(4, b"Conv", &mut node);
        let e = NodeProto::decode(&node[..node.len() - 2]).unwrap_err();
        assert_eq!(e.context, "NodeProto");
        assert!(e.reason.contains("runs past the end"), "{e}");
    }
}
