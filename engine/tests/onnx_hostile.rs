//! The ONNX reader and importer on hostile files: external data that points
//! out of the model's directory (absolute paths, `..`, symlinks, devices,
//! directories), offsets and lengths that overflow or run past the file,
//! dims whose element count overflows or exceeds the cap, and graphs that
//! break the importer's assumptions (missing inputs, wrong ranks, huge
//! folded constants, out-of-range attributes). Each is a clear error naming
//! the tensor or node; none panics. Then proptest mutates real model files
//! and hand-built graphs through load + import.

// The case tables spell each hostile input out in place.
#![allow(clippy::type_complexity)]

use sheepdog_engine::onnx::proto::wire::{bytes_field, int_field};
use std::path::{Path, PathBuf};

use proptest::prelude::*;
use sheepdog_engine::onnx::model::{HostData, OnnxModel, MAX_TENSOR_ELEMENTS};
use sheepdog_engine::onnx::{import, ImportOptions};
use sheepdog_engine::paths::shared_file;

// ---- a minimal protobuf writer for onnx.proto ----


const FLOAT: i64 = 1;
const INT64: i64 = 7;

/// A TensorProto: dims, data type, raw bytes and external-data entries.
fn tensor(name: &str, dims: &[i64], data_type: i64, raw: &[u8], external: &[(&str, &str)]) -> Vec<u8> {
    let mut t = Vec::new();
    for &d in dims {
        int_field(1, d, &mut t);
    }
    int_field(2, data_type, &mut t);
    bytes_field(8, name.as_bytes(), &mut t);
    if !raw.is_empty() {
        bytes_field(9, raw, &mut t);
    }
    for (k, v) in external {
        let mut e = Vec::new();
        bytes_field(1, k.as_bytes(), &mut e);
        bytes_field(2, v.as_bytes(), &mut e);
        bytes_field(13, &e, &mut t);
    }
    if !external.is_empty() {
        int_field(14, 1, &mut t);
    }
    t
}

fn i64_tensor(name: &str, values: &[i64]) -> Vec<u8> {
    let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    tensor(name, &[values.len() as i64], INT64, &raw, &[])
}

fn f32_tensor(name: &str, dims: &[i64], values: &[f32]) -> Vec<u8> {
    let raw: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    tensor(name, dims, FLOAT, &raw, &[])
}

enum Attr<'a> {
    Int(i64),
    Ints(&'a [i64]),
    Floats(&'a [f32]),
    Tensor(Vec<u8>),
}

fn attribute(name: &str, a: &Attr) -> Vec<u8> {
    let mut out = Vec::new();
    bytes_field(1, name.as_bytes(), &mut out);
    match a {
        Attr::Int(v) => {
            int_field(3, *v, &mut out);
            int_field(20, 2, &mut out);
        }
        Attr::Ints(v) => {
            for &x in *v {
                int_field(8, x, &mut out);
            }
            int_field(20, 7, &mut out);
        }
        Attr::Floats(v) => {
            let raw: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
            bytes_field(7, &raw, &mut out);
            int_field(20, 6, &mut out);
        }
        Attr::Tensor(t) => {
            bytes_field(5, t, &mut out);
            int_field(20, 4, &mut out);
        }
    }
    out
}

fn node(name: &str, op: &str, inputs: &[&str], outputs: &[&str], attrs: &[(&str, Attr)]) -> Vec<u8> {
    let mut n = Vec::new();
    for i in inputs {
        bytes_field(1, i.as_bytes(), &mut n);
    }
    for o in outputs {
        bytes_field(2, o.as_bytes(), &mut n);
    }
    bytes_field(3, name.as_bytes(), &mut n);
    bytes_field(4, op.as_bytes(), &mut n);
    for (k, a) in attrs {
        bytes_field(5, &attribute(k, a), &mut n);
    }
    n
}

fn value_info(name: &str, dims: &[i64]) -> Vec<u8> {
    let mut shape = Vec::new();
    for &d in dims {
        let mut dim = Vec::new();
        int_field(1, d, &mut dim);
        bytes_field(1, &dim, &mut shape);
    }
    let mut tt = Vec::new();
    int_field(1, FLOAT, &mut tt);
    bytes_field(2, &shape, &mut tt);
    let mut ty = Vec::new();
    bytes_field(1, &tt, &mut ty);
    let mut v = Vec::new();
    bytes_field(1, name.as_bytes(), &mut v);
    bytes_field(2, &ty, &mut v);
    v
}

/// A model: nodes, initializers, graph inputs and outputs (name, dims).
fn model(nodes: &[Vec<u8>], inits: &[Vec<u8>], inputs: &[(&str, &[i64])], outputs: &[(&str, &[i64])]) -> Vec<u8> {
    let mut g = Vec::new();
    for n in nodes {
        bytes_field(1, n, &mut g);
    }
    for t in inits {
        bytes_field(5, t, &mut g);
    }
    for (name, dims) in inputs {
        bytes_field(11, &value_info(name, dims), &mut g);
    }
    for (name, dims) in outputs {
        bytes_field(12, &value_info(name, dims), &mut g);
    }
    let mut opset = Vec::new();
    int_field(2, 13, &mut opset);
    let mut m = Vec::new();
    int_field(1, 8, &mut m);
    bytes_field(7, &g, &mut m);
    bytes_field(8, &opset, &mut m);
    m
}

/// A fresh directory for one test.
fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sheepdog-onnx-hostile-{}", std::process::id())).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write");
    p
}

/// Loads and imports; the error text (or "ok").
fn load_and_import(path: &Path) -> Result<(), String> {
    let m = OnnxModel::load(path).map_err(|e| e.to_string())?;
    import(&m, ImportOptions::default()).map(|_| ()).map_err(|e| e.to_string())
}

fn expect_err(r: Result<(), String>, needles: &[&str]) -> String {
    let e = r.expect_err("a hostile file must be an error");
    for n in needles {
        assert!(e.contains(n), "error `{e}` does not mention `{n}`");
    }
    e
}

/// A Relu model whose graph holds one extra initializer `w` (the tensor under test).
fn model_with_initializer(t: Vec<u8>) -> Vec<u8> {
    let relu = node("act", "Relu", &["x"], &["y"], &[]);
    model(&[relu], &[t], &[("x", &[1, 4])], &[("y", &[1, 4])])
}

fn external(dims: &[i64], entries: &[(&str, &str)]) -> Vec<u8> {
    model_with_initializer(tensor("w", dims, FLOAT, &[], entries))
}

// ---- external data ----

/// External-data entries of a case, and what its error must mention.
type Entries = Vec<(&'static str, &'static str)>;
type Needles = Vec<&'static str>;
/// Encoded messages (nodes or initializers).
type Protos = Vec<Vec<u8>>;

#[test]
fn external_data_inside_the_directory_reads_exactly_its_range() {
    let d = dir("ext_ok");
    let values: Vec<f32> = (0..6).map(|i| i as f32 * 1.5 - 2.0).collect();
    let mut data = vec![0xAAu8; 8];
    data.extend(values.iter().flat_map(|v| v.to_le_bytes()));
    data.extend([0xBB; 16]);
    write(&d, "w.bin", &data);
    let p = write(&d, "m.onnx", &external(&[2, 3], &[("location", "w.bin"), ("offset", "8"), ("length", "24")]));
    let m = OnnxModel::load(&p).expect("a well-formed external tensor loads");
    let w = &m.initializers["w"];
    assert_eq!(w.dims, vec![2, 3]);
    assert_eq!(w.data, HostData::F32(values));
    // A subdirectory of the model's directory is inside it too.
    std::fs::create_dir_all(d.join("sub")).expect("sub");
    std::fs::rename(d.join("w.bin"), d.join("sub/w.bin")).expect("move");
    let p = write(&d, "m2.onnx", &external(&[2, 3], &[("location", "sub/w.bin"), ("offset", "8")]));
    assert!(OnnxModel::load(&p).is_ok());
}

#[test]
fn external_data_outside_the_directory_is_refused() {
    let d = dir("ext_escape");
    let outside = d.parent().expect("parent").join("secret.bin");
    std::fs::write(&outside, [0u8; 64]).expect("secret");
    let cases: Vec<(&str, Vec<&str>)> = vec![
        ("/etc/passwd", vec!["initializer `w`", "`/etc/passwd`", "absolute"]),
        ("/dev/zero", vec!["initializer `w`", "absolute"]),
        ("../secret.bin", vec!["initializer `w`", "`../secret.bin`", "`..`"]),
        ("a/../../secret.bin", vec!["`..`"]),
        ("", vec!["empty"]),
        ("missing.bin", vec!["missing.bin"]),
    ];
    for (i, (loc, needles)) in cases.iter().enumerate() {
        let p = write(&d, &format!("m{i}.onnx"), &external(&[4], &[("location", loc)]));
        let e = expect_err(OnnxModel::load(&p).map(|_| ()).map_err(|e| e.to_string()), needles);
        assert!(e.contains(&p.display().to_string()), "{e}");
    }
    // Symlinks that leave the directory, one to a device that never ends.
    std::os::unix::fs::symlink(&outside, d.join("link.bin")).expect("symlink");
    std::os::unix::fs::symlink("/dev/zero", d.join("zero.bin")).expect("symlink");
    for loc in ["link.bin", "zero.bin"] {
        let p = write(&d, "sym.onnx", &external(&[4], &[("location", loc)]));
        expect_err(OnnxModel::load(&p).map(|_| ()).map_err(|e| e.to_string()), &["initializer `w`", "outside the model's directory"]);
    }
    // A directory is not a data file.
    std::fs::create_dir_all(d.join("adir")).expect("dir");
    let p = write(&d, "dir.onnx", &external(&[4], &[("location", "adir")]));
    expect_err(OnnxModel::load(&p).map(|_| ()).map_err(|e| e.to_string()), &["`adir`", "not a regular file"]);
}

#[test]
fn external_offsets_and_lengths_are_checked_arithmetic() {
    let d = dir("ext_range");
    write(&d, "w.bin", &[0u8; 16]);
    let cases: Vec<(Entries, Needles)> = vec![
        (vec![("location", "w.bin"), ("offset", "18446744073709551615")], vec!["`w.bin`", "overflows"]),
        (vec![("location", "w.bin"), ("offset", "18446744073709551616")], vec!["offset", "not a non-negative integer"]),
        (vec![("location", "w.bin"), ("offset", "-1")], vec!["offset `-1`"]),
        (vec![("location", "w.bin"), ("offset", "8")], vec!["beyond the end", "16 bytes"]),
        (vec![("location", "w.bin"), ("length", "12")], vec!["length 12 bytes", "need 16"]),
        (vec![("location", "w.bin"), ("length", "18446744073709551615")], vec!["length"]),
    ];
    for (i, (entries, needles)) in cases.iter().enumerate() {
        let p = write(&d, &format!("m{i}.onnx"), &external(&[4], entries));
        expect_err(OnnxModel::load(&p).map(|_| ()).map_err(|e| e.to_string()), needles);
    }
    // Dims that would need more than the file holds: refused before allocating.
    let p = write(&d, "big.onnx", &external(&[1 << 20, 64], &[("location", "w.bin")]));
    expect_err(OnnxModel::load(&p).map(|_| ()).map_err(|e| e.to_string()), &["beyond the end"]);
}

#[test]
fn element_counts_overflow_or_exceed_the_cap_as_errors() {
    let d = dir("dims");
    let cases: Vec<(Vec<i64>, &str)> = vec![
        (vec![i64::MAX, i64::MAX], "overflows"),
        (vec![1 << 40, 1 << 30], "overflows"),
        (vec![1 << 20, 1 << 20], "more than the limit"),
        (vec![4, -3], "negative dimension -3"),
    ];
    for (i, (dims, needle)) in cases.iter().enumerate() {
        let p = write(&d, &format!("m{i}.onnx"), &model_with_initializer(tensor("w", dims, FLOAT, &[], &[])));
        expect_err(OnnxModel::load(&p).map(|_| ()).map_err(|e| e.to_string()), &["initializer `w`", needle]);
    }
    assert_eq!(MAX_TENSOR_ELEMENTS, 1 << 28);
    // Raw data that does not match its dims.
    let p = write(&d, "short.onnx", &model_with_initializer(f32_tensor("w", &[3], &[1.0, 2.0])));
    expect_err(OnnxModel::load(&p).map(|_| ()).map_err(|e| e.to_string()), &["holds 2 values", "need 3"]);
}

#[test]
fn a_model_path_that_is_a_device_or_directory_is_refused() {
    for p in ["/dev/zero", "/tmp"] {
        let e = OnnxModel::load(Path::new(p)).map(|_| ()).expect_err("refused").to_string();
        assert!(e.contains(p) && e.contains("not a regular file"), "{e}");
        let e = OnnxModel::load_safetensors(Path::new(p)).map(|_| ()).expect_err("refused").to_string();
        assert!(e.contains("not a regular file"), "{e}");
    }
}

// ---- importer ----

/// Imports a graph on input `x` [1, 1, 4, 4] with output `y`.
fn import_graph(name: &str, nodes: &[Vec<u8>], inits: &[Vec<u8>]) -> Result<(), String> {
    let d = dir(name);
    let p = write(&d, "m.onnx", &model(nodes, inits, &[("x", &[1, 1, 4, 4])], &[("y", &[1, 1, 4, 4])]));
    load_and_import(&p)
}

fn conv_weight() -> Vec<u8> {
    f32_tensor("w", &[1, 1, 3, 3], &[0.1; 9])
}

#[test]
fn missing_inputs_and_outputs_name_node_op_and_input() {
    let cases: Vec<(Vec<u8>, Vec<&str>)> = vec![
        (node("s", "Shape", &[], &["y"], &[]), vec!["node `s` (Shape)", "input 0 is missing"]),
        (node("i", "Identity", &[], &["y"], &[]), vec!["node `i` (Identity)", "input 0 is missing"]),
        (node("c", "Conv", &["x"], &["y"], &[]), vec!["node `c` (Conv)", "input 1 is missing"]),
        (node("c", "Conv", &["x", ""], &["y"], &[]), vec!["node `c` (Conv)", "input 1 is empty"]),
        (node("g", "Gemm", &["x"], &["y"], &[]), vec!["node `g` (Gemm)", "input 1 is missing"]),
        (node("b", "BatchNormalization", &["x", "w"], &["y"], &[]), vec!["node `b` (BatchNormalization)", "input 2 is missing"]),
        (node("r", "Reshape", &["x"], &["y"], &[]), vec!["node `r` (Reshape)", "input 1 is missing"]),
        (node("ga", "Gather", &["x"], &["y"], &[]), vec!["node `ga` (Gather)", "input 1 is missing"]),
        (node("a", "Add", &["x"], &["y"], &[]), vec!["node `a` (Add)", "input 1 is missing"]),
        (node("u", "Relu", &["x"], &[], &[]), vec!["node `u` (Relu)", "no output"]),
        (node("z", "Relu", &["nowhere"], &["y"], &[]), vec!["node `z` (Relu)", "`nowhere`", "not produced"]),
    ];
    for (n, needles) in cases {
        expect_err(import_graph("missing", &[n], &[conv_weight()]), &needles);
    }
}

#[test]
fn folded_shape_arithmetic_is_checked() {
    let cases: Vec<(Vec<Vec<u8>>, Protos, Needles)> = vec![
        // Concat of nothing, and of constants whose ranks differ.
        (vec![node("cat", "Concat", &[], &["k"], &[("axis", Attr::Int(0))])], vec![], vec!["node `cat` (Concat)", "at least one input"]),
        (
            vec![node("cat", "Concat", &["a", "b"], &["k"], &[("axis", Attr::Int(0))])],
            vec![i64_tensor("a", &[1, 2]), tensor("b", &[1, 1], INT64, &7i64.to_le_bytes(), &[])],
            vec!["node `cat` (Concat)", "differ outside axis"],
        ),
        // Range on an empty start, and one far too long to fold.
        (vec![node("rg", "Range", &["e", "l", "d"], &["k"], &[])], vec![i64_tensor("e", &[]), i64_tensor("l", &[5]), i64_tensor("d", &[1])], vec!["node `rg` (Range)", "input 0", "is empty"]),
        (vec![node("rg", "Range", &["s", "l", "d"], &["k"], &[])], vec![i64_tensor("s", &[0]), i64_tensor("l", &[i64::MAX]), i64_tensor("d", &[1])], vec!["node `rg` (Range)", "elements"]),
        (vec![node("rg", "Range", &["s", "l", "d"], &["k"], &[])], vec![i64_tensor("s", &[0]), i64_tensor("l", &[5]), i64_tensor("d", &[0])], vec!["delta 0"]),
        // ConstantOfShape [1e5, 1e5]: 1e10 elements, refused before allocating.
        (vec![node("cos", "ConstantOfShape", &["shape"], &["k"], &[])], vec![i64_tensor("shape", &[100_000, 100_000])], vec!["node `cos` (ConstantOfShape)", "10000000000 elements"]),
        (vec![node("cos", "ConstantOfShape", &["shape"], &["k"], &[])], vec![i64_tensor("shape", &[i64::MAX, i64::MAX])], vec!["node `cos` (ConstantOfShape)", "overflows"]),
        (vec![node("cos", "ConstantOfShape", &["shape"], &["k"], &[])], vec![i64_tensor("shape", &[4, -1])], vec!["node `cos` (ConstantOfShape)", "negative"]),
        // Broadcasting two constants into 2^40 elements.
        (
            vec![node("mul", "Mul", &["a", "b"], &["k"], &[])],
            vec![tensor("a", &[1 << 13, 1], INT64, &vec![0u8; 8 << 13], &[]), tensor("b", &[1, 1 << 13], INT64, &vec![0u8; 8 << 13], &[])],
            vec!["node `mul` (Mul)", "67108864 elements", "more than the limit"],
        ),
        // Integer overflow in folded arithmetic.
        (vec![node("add", "Add", &["a", "b"], &["k"], &[])], vec![i64_tensor("a", &[i64::MAX]), i64_tensor("b", &[1])], vec!["node `add` (Add)", "overflows"]),
        // Gather on a scalar, Unsqueeze with a repeated axis.
        (vec![node("ga", "Gather", &["a", "i"], &["k"], &[])], vec![tensor("a", &[], INT64, &3i64.to_le_bytes(), &[]), i64_tensor("i", &[0])], vec!["node `ga` (Gather)", "out of range for rank 0"]),
        (vec![node("us", "Unsqueeze", &["a"], &["k"], &[("axes", Attr::Ints(&[1, 1]))])], vec![i64_tensor("a", &[3])], vec!["node `us` (Unsqueeze)", "repeat"]),
        // Slice of constants with mismatched lists folds nothing and then fails by name.
        (vec![node("sl", "Slice", &["a", "st", "en", "ax", "sp"], &["k"], &[])], vec![i64_tensor("a", &[1, 2, 3]), i64_tensor("st", &[0]), i64_tensor("en", &[2]), i64_tensor("ax", &[0]), i64_tensor("sp", &[])], vec!["node `sl` (Slice)"]),
    ];
    for (nodes, inits, needles) in cases {
        let mut nodes = nodes;
        // Consume the folded value so the graph is otherwise valid.
        nodes.push(node("out", "Relu", &["x"], &["y"], &[]));
        expect_err(import_graph("fold", &nodes, &inits), &needles);
    }
}

#[test]
fn runtime_ops_reject_out_of_range_attributes() {
    let w = conv_weight;
    let conv = |attrs: Vec<(&'static str, Attr<'static>)>| node("cv", "Conv", &["x", "w"], &["y"], &attrs);
    let cases: Vec<(Vec<u8>, Vec<Vec<u8>>, Needles)> = vec![
        (conv(vec![("pads", Attr::Ints(&[i64::MAX, 0, 0, 0]))]), vec![w()], vec!["node `cv` (Conv)", "pads"]),
        (conv(vec![("strides", Attr::Ints(&[0, 0]))]), vec![w()], vec!["node `cv` (Conv)", "strides 0"]),
        (conv(vec![("strides", Attr::Ints(&[1]))]), vec![w()], vec!["node `cv` (Conv)", "must have 2 entries"]),
        (conv(vec![("dilations", Attr::Ints(&[1 << 40, 1]))]), vec![w()], vec!["node `cv` (Conv)", "dilations"]),
        (conv(vec![("group", Attr::Int(-1))]), vec![w()], vec!["node `cv` (Conv)", "group -1"]),
        (conv(vec![]), vec![tensor("w", &[1, 1, 0, 3], FLOAT, &[], &[])], vec!["node `cv` (Conv)", "every dim must be >= 1"]),
        (conv(vec![]), vec![f32_tensor("w", &[1, 9], &[0.0; 9])], vec!["node `cv` (Conv)", "only 2-D convolution"]),
        (node("mp", "MaxPool", &["x"], &["y"], &[("kernel_shape", Attr::Ints(&[2, 2])), ("strides", Attr::Ints(&[2]))]), vec![], vec!["node `mp` (MaxPool)", "strides"]),
        (node("mp", "MaxPool", &["x"], &["y"], &[("kernel_shape", Attr::Ints(&[-2, 2]))]), vec![], vec!["node `mp` (MaxPool)", "kernel_shape -2"]),
        (node("rs", "Reshape", &["x", "t"], &["y"], &[]), vec![i64_tensor("t", &[i64::MAX, i64::MAX])], vec!["node `rs` (Reshape)"]),
        (node("rs", "Reshape", &["x", "t"], &["y"], &[]), vec![i64_tensor("t", &[1 << 40, 1 << 40, -1])], vec!["node `rs` (Reshape)", "overflows"]),
        (node("sp", "Split", &["x"], &["y", "z"], &[("axis", Attr::Int(2)), ("split", Attr::Ints(&[-1, 5]))]), vec![], vec!["node `sp` (Split)", "negative split size"]),
        (node("sp", "Split", &["x"], &["y", "z"], &[("axis", Attr::Int(2)), ("split", Attr::Ints(&[i64::MAX, i64::MAX]))]), vec![], vec!["node `sp` (Split)"]),
        (node("sl", "Slice", &["x", "st", "en"], &["y"], &[]), vec![i64_tensor("st", &[0, 0]), i64_tensor("en", &[1])], vec!["node `sl` (Slice)", "same length"]),
        (node("up", "Resize", &["x", "", "sc"], &["y"], &[]), vec![tensor("sc", &[4], FLOAT, &[1f32, 1.0, 1e30, 1e30].iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>(), &[])], vec!["node `up` (Resize)", "only integer spatial upsampling"]),
        (node("up", "Resize", &["x", "", "sc"], &["y"], &[]), vec![tensor("sc", &[4], FLOAT, &[1f32, 1.0, 60000.0, 60000.0].iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>(), &[])], vec!["node `up` (Resize)", "more than the limit"]),
        (node("gp", "GlobalAveragePool", &["v"], &["y"], &[]), vec![], vec!["node `gp` (GlobalAveragePool)"]),
        (node("cc", "Concat", &["x", "x"], &["y"], &[("axis", Attr::Int(7))]), vec![], vec!["node `cc` (Concat)", "axis 7 out of range"]),
        (node("sm", "Softmax", &["x"], &["y"], &[("axis", Attr::Int(-9))]), vec![], vec!["node `sm` (Softmax)", "axis -9"]),
        (node("lr", "LeakyRelu", &["x"], &["y"], &[("alpha", Attr::Floats(&[1.0]))]), vec![], vec![]),
    ];
    for (i, (n, inits, needles)) in cases.into_iter().enumerate() {
        let r = import_graph(&format!("rt{i}"), &[n], &inits);
        if needles.is_empty() {
            // A float-list where a float is expected falls back to the default: imports.
            assert!(r.is_ok(), "{r:?}");
        } else {
            expect_err(r, &needles);
        }
    }
}

#[test]
fn the_graph_total_of_computed_tensors_is_capped() {
    // x upsampled 4096 x to 2^28 elements, then activations of it: the
    // sixteenth activation takes the total past 2^32 elements.
    let scales: Vec<u8> = [1f32, 1.0, 4096.0, 4096.0].iter().flat_map(|v| v.to_le_bytes()).collect();
    let mut nodes = vec![node("up", "Resize", &["x", "", "sc"], &["a0"], &[])];
    let names: Vec<String> = (0..=17).map(|i| format!("a{i}")).collect();
    for i in 0..17 {
        let out = if i == 16 { "y" } else { names[i + 1].as_str() };
        nodes.push(node(&format!("act{i}"), "Sigmoid", &[names[i].as_str()], &[out], &[]));
    }
    let e = expect_err(import_graph("total", &nodes, &[tensor("sc", &[4], FLOAT, &scales, &[])]), &["node `act15` (Sigmoid)", "4294967296 elements in all"]);
    assert!(!e.contains("act14"), "{e}");
}

#[test]
fn a_constant_node_with_external_data_follows_the_same_rules() {
    let t = tensor("c", &[4], FLOAT, &[], &[("location", "/etc/passwd")]);
    let n = node("k", "Constant", &[], &["kk"], &[("value", Attr::Tensor(t))]);
    let relu = node("out", "Relu", &["x"], &["y"], &[]);
    expect_err(import_graph("constant_ext", &[n, relu], &[]), &["node `k` (Constant)", "absolute"]);
}

#[test]
fn a_valid_hand_built_graph_still_imports() {
    // Conv with pads, then a folded reshape target from Shape/Gather/Unsqueeze/Concat.
    let d = dir("valid");
    let p = write(&d, "m2.onnx", &model(
        &[
            node("cv", "Conv", &["x", "w"], &["c"], &[("pads", Attr::Ints(&[1, 1, 1, 1]))]),
            node("sh", "Shape", &["c"], &["s"], &[]),
            node("ga", "Gather", &["s", "i"], &["n"], &[("axis", Attr::Int(0))]),
            node("us", "Unsqueeze", &["n"], &["n1"], &[("axes", Attr::Ints(&[0]))]),
            node("cat", "Concat", &["n1", "rest"], &["target"], &[("axis", Attr::Int(0))]),
            node("rs", "Reshape", &["c", "target"], &["y"], &[]),
        ],
        &[conv_weight(), tensor("i", &[], INT64, &0i64.to_le_bytes(), &[]), i64_tensor("rest", &[1, 4, 4])],
        &[("x", &[1, 1, 4, 4])],
        &[("y", &[1, 1, 4, 4])],
    ));
    let m = OnnxModel::load(&p).expect("load");
    let imp = import(&m, ImportOptions::default()).expect("import");
    assert_eq!(imp.output_dims, vec![vec![1, 1, 4, 4]]);
}

// ---- fuzzing ----

/// Real models copied into one directory (OSNet with its external data).
fn real_models() -> (PathBuf, Vec<(String, Vec<u8>)>) {
    let d = dir("fuzz_real");
    std::fs::copy(shared_file("models/osnet_x0_25_msmt17.onnx.data"), d.join("osnet_x0_25_msmt17.onnx.data")).expect("copy data");
    let models = ["yolo-fastestv2-coco.onnx", "osnet_x0_25_msmt17.onnx"].iter().map(|n| (n.to_string(), std::fs::read(shared_file(&format!("models/{n}"))).expect("model"))).collect();
    (d, models)
}

/// A small graph touching the hardened handlers: Shape, Gather, Concat,
/// Range, ConstantOfShape, Conv, Reshape.
fn small_graph() -> Vec<u8> {
    model(
        &[
            node("cv", "Conv", &["x", "w"], &["c"], &[("pads", Attr::Ints(&[1, 1, 1, 1])), ("strides", Attr::Ints(&[1, 1]))]),
            node("sh", "Shape", &["c"], &["s"], &[]),
            node("ga", "Gather", &["s", "i"], &["n"], &[("axis", Attr::Int(0))]),
            node("rg", "Range", &["r0", "r1", "r2"], &["seq"], &[]),
            node("cos", "ConstantOfShape", &["seq"], &["zeros"], &[]),
            node("cat", "Concat", &["s", "rest"], &["t2"], &[("axis", Attr::Int(0))]),
            node("rs", "Reshape", &["c", "target"], &["y"], &[]),
        ],
        &[
            conv_weight(),
            tensor("i", &[], INT64, &0i64.to_le_bytes(), &[]),
            i64_tensor("r0", &[1]),
            i64_tensor("r1", &[3]),
            i64_tensor("r2", &[1]),
            i64_tensor("rest", &[1]),
            i64_tensor("target", &[1, 1, 4, 4]),
        ],
        &[("x", &[1, 1, 4, 4])],
        &[("y", &[1, 1, 4, 4])],
    )
}

#[test]
fn the_small_fuzz_seed_imports() {
    let d = dir("seed");
    let p = write(&d, "m.onnx", &small_graph());
    load_and_import(&p).expect("the unmutated seed imports");
}

/// Overwrites bytes (half of the edits within the first 32 KiB, where the
/// graph's nodes are, ahead of the initializers' bulk data) and truncates.
fn mutate(mut bytes: Vec<u8>, edits: &[(bool, usize, u8)], cut: Option<usize>) -> Vec<u8> {
    for &(head, at, v) in edits {
        if !bytes.is_empty() {
            let span = if head { bytes.len().min(32 << 10) } else { bytes.len() };
            bytes[at % span] = v;
        }
    }
    if let Some(c) = cut {
        bytes.truncate(c % (bytes.len() + 1));
    }
    bytes
}

fn fuzz_cases() -> u32 {
    std::env::var("SHEEPDOG_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(96)
}

proptest! {
    // 96 cases in CI; `SHEEPDOG_FUZZ_CASES=20000` for a longer run by hand.
    #![proptest_config(ProptestConfig { cases: fuzz_cases(), ..ProptestConfig::default() })]

    #[test]
    fn mutated_real_models_never_panic(which in 0usize..2, edits in proptest::collection::vec((any::<bool>(), any::<usize>(), any::<u8>()), 1..8), cut in proptest::option::of(any::<usize>())) {
        let (d, models) = real_models();
        let (name, bytes) = &models[which];
        let p = write(&d, name, &mutate(bytes.clone(), &edits, cut));
        let _ = load_and_import(&p);
    }

    #[test]
    fn mutated_small_graphs_never_panic(edits in proptest::collection::vec((any::<bool>(), any::<usize>(), any::<u8>()), 1..6), cut in proptest::option::of(any::<usize>())) {
        let d = dir("fuzz_small");
        let p = write(&d, "m.onnx", &mutate(small_graph(), &edits, cut));
        let _ = load_and_import(&p);
    }
}

/// Elements of the tensors a graph computes (views excluded), as the importer's budget counts them.
fn computed_elements(g: &sheepdog_engine::graph::Graph) -> usize {
    g.nodes.iter().filter(|n| !matches!(n.op, sheepdog_engine::graph::Op::Reshape { .. } | sheepdog_engine::graph::Op::Input)).map(|n| g.shape(n.output).numel()).sum()
}

#[test]
fn the_real_networks_fit_the_computed_tensor_budget_with_room() {
    use sheepdog_engine::onnx::import::MAX_RUNTIME_ELEMENTS;
    let osnet = OnnxModel::load(&shared_file("models/osnet_x0_25_msmt17.onnx")).expect("osnet");
    let per_crop = computed_elements(&import(&osnet, ImportOptions { batch: Some(1) }).expect("import").graph);
    let fv2 = OnnxModel::load(&shared_file("models/yolo-fastestv2-coco.onnx")).expect("fastestv2");
    let per_image = computed_elements(&import(&fv2, ImportOptions { batch: Some(1) }).expect("import").graph);
    eprintln!("computed elements: OSNet {per_crop} per crop, Yolo-FastestV2 {per_image} per image; budget {MAX_RUNTIME_ELEMENTS}");
    // 512 people re-identified in one batch, 64 camera images in one detection.
    assert!(per_crop * 512 < MAX_RUNTIME_ELEMENTS, "{per_crop}");
    assert!(per_image * 64 < MAX_RUNTIME_ELEMENTS, "{per_image}");
    // And the importer agrees at those batches.
    assert!(import(&osnet, ImportOptions { batch: Some(512) }).is_ok());
}
