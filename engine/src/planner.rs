//! Buffer planning shared by every backend: liveness over the node order,
//! then best-fit reuse of freed buffers. A YOLOv8n graph of ~150 values
//! needs a handful of buffers instead of one per value.

use crate::graph::{Graph, Op};

/// Which buffer ("slot") holds each value, and how large each slot is.
#[derive(Clone, Debug)]
pub struct BufferPlan {
    /// `slot_of[value]`.
    pub slot_of: Vec<usize>,
    /// Size of every slot in f32 elements.
    pub slot_len: Vec<usize>,
}

impl BufferPlan {
    pub fn new(graph: &Graph) -> Self {
        let n_values = graph.shapes.len();
        // A reshape is an alias: its value lives in the buffer of the value
        // it reshapes (its root), and that buffer stays alive for both.
        let mut root: Vec<usize> = (0..n_values).collect();
        for node in &graph.nodes {
            if matches!(node.op, Op::Reshape { .. }) {
                root[node.output.0] = root[node.inputs[0].0];
            }
        }
        let mut last_use = vec![None; n_values];
        for (i, node) in graph.nodes.iter().enumerate() {
            for v in &node.inputs {
                last_use[root[v.0]] = Some(i);
            }
        }
        // Inputs are written by the host and outputs read back: neither may
        // share a buffer with anything else.
        let mut pinned = vec![false; n_values];
        for v in graph.inputs.iter().chain(&graph.outputs) {
            pinned[root[v.0]] = true;
        }
        let mut slot_of = vec![usize::MAX; n_values];
        let mut slot_len: Vec<usize> = Vec::new();
        let mut free: Vec<usize> = Vec::new();
        for (i, node) in graph.nodes.iter().enumerate() {
            let v = node.output.0;
            if root[v] != v {
                slot_of[v] = slot_of[root[v]];
                continue;
            }
            let need = graph.shapes[v].numel().max(1);
            let slot = if pinned[v] || matches!(node.op, Op::Input) {
                slot_len.push(need);
                slot_len.len() - 1
            } else {
                take_best_fit(&mut free, &mut slot_len, need)
            };
            slot_of[v] = slot;
            let mut release = |value: usize| {
                if !pinned[value] && !free.contains(&slot_of[value]) {
                    free.push(slot_of[value]);
                }
            };
            for input in &node.inputs {
                if last_use[root[input.0]] == Some(i) {
                    release(root[input.0]);
                }
            }
            if last_use[v].is_none() {
                release(v);
            }
        }
        Self { slot_of, slot_len }
    }

    pub fn total_bytes(&self) -> usize {
        self.slot_len.iter().sum::<usize>() * 4
    }
}

/// The smallest free slot that fits; else the largest free slot, grown; else a new slot.
fn take_best_fit(free: &mut Vec<usize>, slot_len: &mut Vec<usize>, need: usize) -> usize {
    let fitting = free.iter().enumerate().filter(|(_, &s)| slot_len[s] >= need).min_by_key(|(_, &s)| slot_len[s]);
    if let Some((i, _)) = fitting {
        return free.swap_remove(i);
    }
    if let Some((i, _)) = free.iter().enumerate().max_by_key(|(_, &s)| slot_len[s]) {
        let s = free.swap_remove(i);
        slot_len[s] = need;
        return s;
    }
    slot_len.push(need);
    slot_len.len() - 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::{Activation, Shape};

    /// A chain a -> b -> c -> d of same-sized values needs two intermediate
    /// buffers, and no value shares a slot with a live one.
    #[test]
    fn chain_reuses_buffers_without_aliasing_live_values() {
        let mut g = Graph::new();
        let x = g.input(Shape::new(1, 4, 8, 8));
        let mut v = x;
        let mut values = vec![x];
        for i in 0..6 {
            v = g.push(Op::Activation(Activation::Relu), &[v], format!("relu{i}")).unwrap();
            values.push(v);
        }
        let skip = g.push(Op::Binary(crate::graph::BinaryOp::Add), &[v, values[3]], "add").unwrap();
        g.mark_output(skip);
        let plan = BufferPlan::new(&g);
        // input + output pinned, intermediates ping-pong plus the skip value.
        assert_eq!(plan.slot_len.len(), 5, "{plan:?}");
        // values[3] is alive until the add: nothing written after it may reuse its slot.
        for later in &values[4..] {
            assert_ne!(plan.slot_of[later.0], plan.slot_of[values[3].0]);
        }
        assert_ne!(plan.slot_of[skip.0], plan.slot_of[v.0]);
    }
}
