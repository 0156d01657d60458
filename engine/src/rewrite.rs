//! The graph-rewrite pass between building a graph and lowering it to a
//! backend, in the style of wonnx's optimizer: models and the ONNX importer
//! record ops as the network states them (conv, batch norm, activation, add,
//! pad, ...) and this pass, the same for every model, folds and fuses them:
//!
//! - batch norm folded into the convolution before it (the only place that
//!   folding is written), else turned into a per-channel 1x1 depthwise conv;
//! - an activation fused into the convolution before it;
//! - a residual add fused into a linear convolution (`act(conv + b + r)`);
//! - a gated sum `x * g + y` (g per channel) fused into one `ScaleAdd`;
//! - ShuffleNet's channel shuffle (reshape -> transpose -> reshape -> two
//!   halves) as one channel-shuffle copy and two channel ranges;
//! - a zero pad folded into the convolution that reads it;
//! - identity ops (a linear activation, a full slice, a one-input concat,
//!   a reshape to the same shape) and dead nodes removed.
//!
//! A fused node takes the place of the later of the two nodes it replaces,
//! so every value it reads already exists there. The result is rebuilt
//! through [`Graph::push`], so every shape is inferred and checked again.

use std::sync::Arc;

use crate::error::Result;
use crate::graph::{Activation, BatchNorm, BinaryOp, Conv2d, Graph, Node, Op, Shape, ValueId};

/// How many times each rewrite fired.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RewriteStats {
    pub batch_norms_folded: usize,
    pub batch_norms_converted: usize,
    pub activations_fused: usize,
    pub residuals_fused: usize,
    pub gated_sums_fused: usize,
    pub shuffles_fused: usize,
    pub pads_folded: usize,
    pub identities_removed: usize,
    pub dead_removed: usize,
}

/// `graph` rewritten (see the module documentation).
pub fn optimize(graph: &Graph) -> Result<Graph> {
    optimize_with_stats(graph).map(|(g, _)| g)
}

/// `graph` rewritten, with what fired.
pub fn optimize_with_stats(graph: &Graph) -> Result<(Graph, RewriteStats)> {
    let mut w = Work::new(graph);
    w.run_to_fixpoint();
    // A batch norm that no conv could take becomes a conv of its own (then
    // an activation after it may still fuse).
    if w.convert_batch_norms() {
        w.run_to_fixpoint();
    }
    let stats = w.stats;
    let out = w.rebuild()?;
    tracing::debug!(?stats, nodes_before = graph.nodes.len(), nodes_after = out.nodes.len(), "graph rewrite");
    Ok((out, stats))
}

/// `w * scale` per output channel and `b * scale + shift`: batch norm after a
/// convolution, folded into it.
pub fn fold_batch_norm(conv: &Conv2d, bn: &BatchNorm) -> Conv2d {
    let (scale, shift) = bn.scale_shift();
    let oc = conv.out_channels;
    let per = conv.weight.len() / oc.max(1);
    let mut weight = conv.weight.as_ref().clone();
    for (o, row) in weight.chunks_mut(per.max(1)).enumerate().take(oc) {
        for v in row {
            *v *= scale[o];
        }
    }
    let bias = (0..oc).map(|o| conv.bias.as_ref().map_or(0.0, |b| b[o]) * scale[o] + shift[o]).collect();
    Conv2d { weight: Arc::new(weight), bias: Some(Arc::new(bias)), ..conv.clone() }
}

/// A batch norm on its own as a 1x1 depthwise convolution of `channels`.
fn batch_norm_as_conv(bn: &BatchNorm) -> Conv2d {
    let (scale, shift) = bn.scale_shift();
    Conv2d {
        weight: Arc::new(scale),
        bias: Some(Arc::new(shift)),
        out_channels: bn.channels(),
        kernel: (1, 1),
        stride: (1, 1),
        padding: (0, 0, 0, 0),
        dilation: (1, 1),
        groups: bn.channels(),
        activation: Activation::None,
    }
}

/// The graph being rewritten: nodes in execution order, removed ones `None`;
/// value ids (and shapes) stay those of the input graph until the rebuild.
struct Work {
    nodes: Vec<Option<Node>>,
    shapes: Vec<Shape>,
    outputs: Vec<ValueId>,
    stats: RewriteStats,
}

/// Node indices and use counts of the current graph.
struct Index {
    producer: Vec<Option<usize>>,
    /// Uses as a node input, plus one per graph-output mark.
    uses: Vec<usize>,
    is_output: Vec<bool>,
}

/// One rewrite tried at node `i`: whether it changed the graph.
type Rule = fn(&mut Work, &Index, usize) -> bool;

impl Work {
    fn new(g: &Graph) -> Self {
        Self { nodes: g.nodes.iter().cloned().map(Some).collect(), shapes: g.shapes.clone(), outputs: g.outputs.clone(), stats: RewriteStats::default() }
    }

    fn index(&self) -> Index {
        let n = self.shapes.len();
        let mut idx = Index { producer: vec![None; n], uses: vec![0; n], is_output: vec![false; n] };
        for (i, node) in self.nodes.iter().enumerate() {
            let Some(node) = node else { continue };
            idx.producer[node.output.0] = Some(i);
            for v in &node.inputs {
                idx.uses[v.0] += 1;
            }
        }
        for v in &self.outputs {
            idx.uses[v.0] += 1;
            idx.is_output[v.0] = true;
        }
        idx
    }

    fn node(&self, i: usize) -> Option<&Node> {
        self.nodes.get(i).and_then(Option::as_ref)
    }

    /// The node producing `v` if `v` feeds nothing but one node (and is no
    /// graph output): `(index, node)`.
    fn sole_producer<'a>(&'a self, idx: &Index, v: ValueId) -> Option<(usize, &'a Node)> {
        if idx.uses[v.0] != 1 || idx.is_output[v.0] {
            return None;
        }
        let p = idx.producer[v.0]?;
        self.node(p).map(|n| (p, n))
    }

    /// Replaces node `consumer` by `fused` (which produces the consumer's
    /// output) and removes node `producer`.
    fn fuse(&mut self, producer: usize, consumer: usize, op: Op, inputs: Vec<ValueId>) {
        let Some(old) = self.nodes[consumer].take() else { return };
        let label = self.nodes[producer].take().map_or(old.label.clone(), |p| p.label);
        self.nodes[consumer] = Some(Node { op, inputs, output: old.output, label });
    }

    fn run_to_fixpoint(&mut self) {
        const RULES: [Rule; 8] = [remove_dead, remove_identity, fold_bn_into_conv, fuse_activation, fuse_residual, fuse_gated_sum, fold_pad, fuse_shuffle];
        loop {
            let mut changed = false;
            for rule in RULES {
                for i in 0..self.nodes.len() {
                    if self.nodes[i].is_none() {
                        continue;
                    }
                    let idx = self.index();
                    changed |= rule(self, &idx, i);
                }
            }
            if !changed {
                break;
            }
        }
    }

    fn convert_batch_norms(&mut self) -> bool {
        let mut changed = false;
        for node in self.nodes.iter_mut().flatten() {
            if let Op::BatchNorm(bn) = &node.op {
                node.op = Op::Conv2d(batch_norm_as_conv(bn));
                self.stats.batch_norms_converted += 1;
                changed = true;
            }
        }
        changed
    }

    /// Replaces every use of `from` by `to`.
    fn rename(&mut self, from: ValueId, to: ValueId) {
        for node in self.nodes.iter_mut().flatten() {
            for v in &mut node.inputs {
                if *v == from {
                    *v = to;
                }
            }
        }
    }

    /// The live nodes pushed into a fresh graph (shapes inferred again).
    fn rebuild(self) -> Result<Graph> {
        let mut out = Graph::new();
        let mut map: Vec<Option<ValueId>> = vec![None; self.shapes.len()];
        let get = |map: &[Option<ValueId>], v: ValueId| {
            map[v.0].ok_or_else(|| crate::error::EngineError::Input(format!("rewrite: value {} read before it is computed", v.0)))
        };
        for node in self.nodes.into_iter().flatten() {
            let v = match node.op {
                Op::Input => out.input(self.shapes[node.output.0]),
                op => {
                    let inputs = node.inputs.iter().map(|&v| get(&map, v)).collect::<Result<Vec<_>>>()?;
                    out.push(op, &inputs, node.label)?
                }
            };
            map[node.output.0] = Some(v);
        }
        for v in &self.outputs {
            out.mark_output(get(&map, *v)?);
        }
        Ok(out)
    }
}

fn remove_dead(w: &mut Work, idx: &Index, i: usize) -> bool {
    let Some(node) = w.node(i) else { return false };
    if matches!(node.op, Op::Input) || idx.uses[node.output.0] > 0 {
        return false;
    }
    w.nodes[i] = None;
    w.stats.dead_removed += 1;
    true
}

/// An op whose output equals its input: its readers read the input instead.
fn remove_identity(w: &mut Work, idx: &Index, i: usize) -> bool {
    let Some(node) = w.node(i) else { return false };
    let Some(&x) = node.inputs.first() else { return false };
    let s = w.shapes[x.0];
    let identity = match &node.op {
        Op::Activation(Activation::None) | Op::Concat => node.inputs.len() == 1,
        Op::Reshape { shape } => *shape == s,
        Op::SliceChannels { start, len } => *start == 0 && *len == s.c,
        Op::ChannelShuffle { groups } => *groups == 1 || *groups == s.c,
        Op::Permute { perm, shape, .. } => *shape == s && perm.iter().enumerate().all(|(a, &p)| a == p),
        _ => false,
    };
    // A graph output keeps its own node (it is read back from its own buffer).
    if !identity || idx.is_output[node.output.0] {
        return false;
    }
    let y = node.output;
    w.nodes[i] = None;
    w.rename(y, x);
    w.stats.identities_removed += 1;
    true
}

fn fold_bn_into_conv(w: &mut Work, idx: &Index, i: usize) -> bool {
    let Some(Node { op: Op::BatchNorm(bn), inputs, .. }) = w.node(i) else { return false };
    let Some((p, Node { op: Op::Conv2d(c), inputs: conv_in, .. })) = w.sole_producer(idx, inputs[0]) else { return false };
    // A fused residual is not scaled by the norm; an activation comes first.
    if conv_in.len() != 1 || c.activation != Activation::None {
        return false;
    }
    let folded = fold_batch_norm(c, bn);
    let conv_in = conv_in.clone();
    w.fuse(p, i, Op::Conv2d(folded), conv_in);
    w.stats.batch_norms_folded += 1;
    true
}

fn fuse_activation(w: &mut Work, idx: &Index, i: usize) -> bool {
    let Some(Node { op: Op::Activation(act), inputs, .. }) = w.node(i) else { return false };
    let act = *act;
    let Some((p, Node { op: Op::Conv2d(c), inputs: conv_in, .. })) = w.sole_producer(idx, inputs[0]) else { return false };
    if c.activation != Activation::None {
        return false;
    }
    let fused = Conv2d { activation: act, ..c.clone() };
    let conv_in = conv_in.clone();
    w.fuse(p, i, Op::Conv2d(fused), conv_in);
    w.stats.activations_fused += 1;
    true
}

/// The two operands of an add of equal shapes (no broadcasting), else None.
fn plain_add(w: &Work, node: &Node) -> Option<(ValueId, ValueId)> {
    if !matches!(node.op, Op::Binary(BinaryOp::Add)) || node.inputs.len() != 2 {
        return None;
    }
    let (a, b) = (node.inputs[0], node.inputs[1]);
    (a != b && w.shapes[a.0] == w.shapes[b.0]).then_some((a, b))
}

/// `conv(x) + r` as the conv with `r` as its residual input.
fn fuse_residual(w: &mut Work, idx: &Index, i: usize) -> bool {
    let Some(node) = w.node(i) else { return false };
    let Some((a, b)) = plain_add(w, node) else { return false };
    for (conv, other) in [(a, b), (b, a)] {
        let Some((p, Node { op: Op::Conv2d(c), inputs: conv_in, .. })) = w.sole_producer(idx, conv) else { continue };
        if conv_in.len() != 1 || c.activation != Activation::None {
            continue;
        }
        let (op, inputs) = (Op::Conv2d(c.clone()), vec![conv_in[0], other]);
        w.fuse(p, i, op, inputs);
        w.stats.residuals_fused += 1;
        return true;
    }
    false
}

/// `x * g + y` with `g` one value per (n, c) plane as one ScaleAdd.
fn fuse_gated_sum(w: &mut Work, idx: &Index, i: usize) -> bool {
    let Some(node) = w.node(i) else { return false };
    let Some((a, b)) = plain_add(w, node) else { return false };
    let out = w.shapes[a.0];
    let gate = Shape::new(out.n, out.c, 1, 1);
    for (prod, other) in [(a, b), (b, a)] {
        let Some((p, mul)) = w.sole_producer(idx, prod) else { continue };
        if !matches!(mul.op, Op::Binary(BinaryOp::Mul)) || mul.inputs.len() != 2 {
            continue;
        }
        let (m0, m1) = (mul.inputs[0], mul.inputs[1]);
        let (x, g) = match (w.shapes[m0.0], w.shapes[m1.0]) {
            (s0, s1) if s0 == out && s1 == gate => (m0, m1),
            (s0, s1) if s1 == out && s0 == gate => (m1, m0),
            _ => continue,
        };
        w.fuse(p, i, Op::ScaleAdd, vec![x, g, other]);
        w.stats.gated_sums_fused += 1;
        return true;
    }
    false
}

/// A zero pad read only by a convolution becomes the convolution's padding.
fn fold_pad(w: &mut Work, idx: &Index, i: usize) -> bool {
    let Some(Node { op: Op::Conv2d(c), inputs, .. }) = w.node(i) else { return false };
    let Some((p, Node { op: Op::Pad { top, left, bottom, right, value }, inputs: pad_in, .. })) = w.sole_producer(idx, inputs[0]) else { return false };
    if *value != 0.0 {
        return false;
    }
    let (pt, pl, pb, pr) = c.padding;
    let conv = Conv2d { padding: (pt + top, pl + left, pb + bottom, pr + right), ..c.clone() };
    let mut new_inputs = inputs.clone();
    new_inputs[0] = pad_in[0];
    w.nodes[p] = None;
    if let Some(node) = w.nodes[i].as_mut() {
        node.op = Op::Conv2d(conv);
        node.inputs = new_inputs;
    }
    w.stats.pads_folded += 1;
    true
}

/// ShuffleNetV2's shuffle as exported from PyTorch: the data viewed as
/// `[a, b, p]` and transposed to `[b, a, p]` (`perm [1, 0, 2]`). That is a
/// channel shuffle with `a` groups of the same data seen as `a*b` channels
/// of `p` pixels: output channel `j*a + i` is input channel `i*b + j`, one
/// contiguous plane copy each instead of an index computation per element.
/// Free reshapes put it between the views the permute had.
fn fuse_shuffle(w: &mut Work, _idx: &Index, i: usize) -> bool {
    let Some(Node { op: Op::Permute { dims, perm, shape }, inputs, output, label }) = w.node(i) else { return false };
    if dims.len() != 3 || perm.as_slice() != [1, 0, 2] || dims[0] < 2 || dims[1] < 2 {
        return false;
    }
    let (x, out, shape, label, dims) = (inputs[0], *output, *shape, label.clone(), dims.clone());
    let planes = Shape::new(1, dims[0] * dims[1], 1, dims[2]);
    let (view_in, shuffled) = (ValueId(w.shapes.len()), ValueId(w.shapes.len() + 1));
    w.shapes.extend([planes, planes]);
    let node = |op, input, output, suffix: &str| Some(Node { op, inputs: vec![input], output, label: format!("{label}{suffix}") });
    w.nodes[i] = node(Op::Reshape { shape: planes }, x, view_in, ".planes");
    w.nodes.insert(i + 1, node(Op::ChannelShuffle { groups: dims[0] }, view_in, shuffled, ""));
    w.nodes.insert(i + 2, node(Op::Reshape { shape }, shuffled, out, ".view"));
    w.stats.shuffles_fused += 1;
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::CpuGraph;

    fn conv(oc: usize, ic: usize, k: usize, pad: usize, act: Activation, seed: u32) -> Conv2d {
        let n = oc * ic * k * k;
        let weight = (0..n).map(|i| (((i as u32).wrapping_mul(2654435761) ^ seed) % 17) as f32 / 8.0 - 1.0).collect();
        let bias = (0..oc).map(|i| i as f32 * 0.1 - 0.2).collect();
        Conv2d {
            weight: Arc::new(weight),
            bias: Some(Arc::new(bias)),
            out_channels: oc,
            kernel: (k, k),
            stride: (1, 1),
            padding: (pad, pad, pad, pad),
            dilation: (1, 1),
            groups: 1,
            activation: act,
        }
    }

    fn input_bytes(g: &Graph) -> Vec<Vec<u8>> {
        g.inputs
            .iter()
            .enumerate()
            .map(|(k, v)| {
                let vals: Vec<f32> = (0..g.shape(*v).numel()).map(|i| ((i * 7 + k * 3) % 11) as f32 / 5.0 - 1.0).collect();
                bytemuck::cast_slice(&vals).to_vec()
            })
            .collect()
    }

    /// The graph as built and as rewritten give the same outputs on the CPU
    /// reference (which runs batch norms and unfused ops as they are).
    fn assert_same_outputs(before: &Graph, after: &Graph) {
        let bytes = input_bytes(before);
        let refs: Vec<&[u8]> = bytes.iter().map(Vec::as_slice).collect();
        let want = CpuGraph::new_unoptimized(before.clone()).run(&refs).unwrap();
        let got = CpuGraph::new_unoptimized(after.clone()).run(&refs).unwrap();
        for (w, g) in want.iter().zip(&got) {
            assert_eq!(w.len(), g.len());
            for (a, b) in w.iter().zip(g) {
                assert!((a - b).abs() <= 1e-5 * (1.0 + a.abs()), "{a} vs {b}");
            }
        }
    }

    fn ops(g: &Graph) -> Vec<&'static str> {
        g.nodes.iter().map(|n| n.op.name()).collect()
    }

    fn bn(c: usize) -> BatchNorm {
        let f = |k: f32| Arc::new((0..c).map(|i| k + i as f32 * 0.25).collect::<Vec<f32>>());
        BatchNorm { gamma: f(0.5), beta: f(-0.3), mean: f(0.2), var: f(1.5), eps: 1e-3 }
    }

    /// conv -> batch norm -> SiLU is one conv: weight scaled by
    /// gamma / sqrt(var + eps), bias beta + (b - mean) * that, SiLU fused.
    #[test]
    fn conv_batch_norm_activation_become_one_conv() {
        let mut g = Graph::new();
        let x = g.input(Shape::new(1, 2, 5, 5));
        let c = conv(3, 2, 3, 1, Activation::None, 1);
        let y = g.push(Op::Conv2d(c.clone()), &[x], "conv").unwrap();
        let y = g.push(Op::BatchNorm(bn(3)), &[y], "bn").unwrap();
        let y = g.push(Op::Activation(Activation::Silu), &[y], "act").unwrap();
        g.mark_output(y);
        let (r, stats) = optimize_with_stats(&g).unwrap();
        assert_eq!(ops(&r), ["input", "conv2d"]);
        assert_eq!((stats.batch_norms_folded, stats.activations_fused), (1, 1));
        let Op::Conv2d(f) = &r.nodes[1].op else { panic!() };
        assert_eq!(f.activation, Activation::Silu);
        let b = bn(3);
        let per = 2 * 9;
        for o in 0..3 {
            let scale = b.gamma[o] / (b.var[o] + b.eps).sqrt();
            assert!((f.weight[o * per + 4] - c.weight[o * per + 4] * scale).abs() < 1e-6);
            let want = b.beta[o] + (c.bias.as_ref().unwrap()[o] - b.mean[o]) * scale;
            assert!((f.bias.as_ref().unwrap()[o] - want).abs() < 1e-6);
        }
        assert_same_outputs(&g, &r);
    }

    /// A batch norm after something other than a conv becomes a 1x1
    /// depthwise conv (weight = scale, bias = shift), and the ReLU after it fuses.
    #[test]
    fn a_lone_batch_norm_becomes_a_depthwise_conv() {
        let mut g = Graph::new();
        let x = g.input(Shape::new(2, 3, 4, 4));
        let y = g.push(Op::MaxPool { kernel: (2, 2), stride: (2, 2), padding: (0, 0) }, &[x], "pool").unwrap();
        let y = g.push(Op::BatchNorm(bn(3)), &[y], "bn").unwrap();
        let y = g.push(Op::Activation(Activation::Relu), &[y], "relu").unwrap();
        g.mark_output(y);
        let (r, stats) = optimize_with_stats(&g).unwrap();
        assert_eq!(ops(&r), ["input", "maxpool", "conv2d"]);
        assert_eq!((stats.batch_norms_converted, stats.activations_fused), (1, 1));
        let Op::Conv2d(c) = &r.nodes[2].op else { panic!() };
        assert_eq!((c.groups, c.kernel, c.activation), (3, (1, 1), Activation::Relu));
        assert_eq!(*c.weight, bn(3).scale_shift().0);
        assert_same_outputs(&g, &r);
    }

    /// An activation is not fused into a conv whose output is also read elsewhere.
    #[test]
    fn a_shared_conv_output_keeps_its_activation_apart() {
        let mut g = Graph::new();
        let x = g.input(Shape::new(1, 2, 4, 4));
        let y = g.push(Op::Conv2d(conv(2, 2, 1, 0, Activation::None, 2)), &[x], "conv").unwrap();
        let a = g.push(Op::Activation(Activation::Relu), &[y], "relu").unwrap();
        let s = g.push(Op::Binary(BinaryOp::Mul), &[a, y], "mul").unwrap();
        g.mark_output(s);
        let r = optimize(&g).unwrap();
        assert_eq!(ops(&r), ["input", "conv2d", "activation", "binary"]);
    }

    /// relu(conv(x) + skip): the add becomes the conv's residual input and the
    /// ReLU its activation, at the add's place (the skip is computed after the conv).
    #[test]
    fn residual_add_and_activation_fuse_into_the_conv() {
        let mut g = Graph::new();
        let x = g.input(Shape::new(1, 2, 4, 4));
        let y = g.push(Op::Conv2d(conv(2, 2, 3, 1, Activation::None, 3)), &[x], "conv").unwrap();
        let skip = g.push(Op::Activation(Activation::Sigmoid), &[x], "skip").unwrap();
        let s = g.push(Op::Binary(BinaryOp::Add), &[skip, y], "add").unwrap();
        let s = g.push(Op::Activation(Activation::Relu), &[s], "relu").unwrap();
        g.mark_output(s);
        let (r, stats) = optimize_with_stats(&g).unwrap();
        assert_eq!(ops(&r), ["input", "activation", "conv2d"]);
        assert_eq!((stats.residuals_fused, stats.activations_fused), (1, 1));
        assert_eq!(r.nodes[2].inputs, vec![ValueId(0), r.nodes[1].output]);
        let Op::Conv2d(c) = &r.nodes[2].op else { panic!() };
        assert_eq!(c.activation, Activation::Relu);
        assert_same_outputs(&g, &r);
    }

    /// x * g + y with a per-channel gate is one ScaleAdd reading (x, g, y).
    #[test]
    fn gated_sum_becomes_one_scale_add() {
        let mut g = Graph::new();
        let x = g.input(Shape::new(2, 3, 4, 4));
        let gate = g.input(Shape::new(2, 3, 1, 1));
        let y = g.input(Shape::new(2, 3, 4, 4));
        let p = g.push(Op::Binary(BinaryOp::Mul), &[gate, x], "mul").unwrap();
        let s = g.push(Op::Binary(BinaryOp::Add), &[y, p], "add").unwrap();
        g.mark_output(s);
        let (r, stats) = optimize_with_stats(&g).unwrap();
        assert_eq!(ops(&r), ["input", "input", "input", "scale_add"]);
        assert_eq!(stats.gated_sums_fused, 1);
        assert_eq!(r.nodes[3].inputs, vec![ValueId(0), ValueId(1), ValueId(2)]);
        assert_same_outputs(&g, &r);
    }

    /// A zero pad before a conv becomes the conv's padding; a non-zero one stays.
    #[test]
    fn zero_pad_folds_into_the_conv() {
        let mut g = Graph::new();
        let x = g.input(Shape::new(1, 2, 5, 5));
        let p = g.push(Op::Pad { top: 1, left: 2, bottom: 0, right: 1, value: 0.0 }, &[x], "pad").unwrap();
        let y = g.push(Op::Conv2d(conv(2, 2, 3, 1, Activation::None, 4)), &[p], "conv").unwrap();
        let q = g.push(Op::Pad { top: 1, left: 1, bottom: 1, right: 1, value: 1.0 }, &[x], "pad1").unwrap();
        let z = g.push(Op::Conv2d(conv(2, 2, 3, 0, Activation::None, 5)), &[q], "conv1").unwrap();
        g.mark_output(y);
        g.mark_output(z);
        let (r, stats) = optimize_with_stats(&g).unwrap();
        assert_eq!(ops(&r), ["input", "conv2d", "pad", "conv2d"]);
        assert_eq!(stats.pads_folded, 1);
        let Op::Conv2d(c) = &r.nodes[1].op else { panic!() };
        assert_eq!(c.padding, (2, 3, 1, 2));
        assert_same_outputs(&g, &r);
    }

    /// Identity ops vanish (their readers read the input) and so do nodes
    /// nothing reads; graph outputs stay.
    #[test]
    fn identity_and_dead_nodes_are_removed() {
        let mut g = Graph::new();
        let x = g.input(Shape::new(1, 4, 3, 3));
        let a = g.push(Op::Activation(Activation::None), &[x], "linear").unwrap();
        let b = g.push(Op::SliceChannels { start: 0, len: 4 }, &[a], "full").unwrap();
        let c = g.push(Op::Concat, &[b], "one").unwrap();
        let d = g.push(Op::Reshape { shape: Shape::new(1, 4, 3, 3) }, &[c], "same").unwrap();
        let _dead = g.push(Op::Activation(Activation::Relu), &[d], "unused").unwrap();
        let _dead2 = g.push(Op::Upsample { scale_h: 2, scale_w: 2 }, &[_dead], "unused2").unwrap();
        let e = g.push(Op::Activation(Activation::Sigmoid), &[d], "sigmoid").unwrap();
        let f = g.push(Op::Activation(Activation::None), &[e], "kept").unwrap();
        g.mark_output(f);
        let (r, stats) = optimize_with_stats(&g).unwrap();
        assert_eq!(ops(&r), ["input", "activation", "activation"]);
        assert_eq!(r.nodes[1].inputs, vec![ValueId(0)]);
        assert_eq!((stats.identities_removed, stats.dead_removed), (4, 2));
        assert_same_outputs(&g, &r);
    }

    /// reshape [1, C, H, W] -> [C/2, 2, HW], transpose (1, 0, 2): one channel
    /// shuffle with C/2 groups, channels 0, 2, 4, ... then 1, 3, 5, ...
    #[test]
    fn shufflenet_transpose_becomes_a_channel_shuffle() {
        let mut g = Graph::new();
        let x = g.input(Shape::new(1, 6, 2, 3));
        let v = g.push(Op::Reshape { shape: Shape::new(1, 3, 2, 6) }, &[x], "view").unwrap();
        let t = g.push(Op::Permute { dims: vec![3, 2, 6], perm: vec![1, 0, 2], shape: Shape::new(1, 2, 3, 6) }, &[v], "transpose").unwrap();
        let half = g.push(Op::Reshape { shape: Shape::new(2, 3, 2, 3) }, &[t], "halves").unwrap();
        g.mark_output(half);
        let (r, stats) = optimize_with_stats(&g).unwrap();
        assert_eq!(stats.shuffles_fused, 1);
        assert!(ops(&r).contains(&"channel_shuffle") && !ops(&r).contains(&"permute"), "{:?}", ops(&r));
        assert_same_outputs(&g, &r);
    }
}
