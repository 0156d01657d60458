#!/usr/bin/env python3
"""onnxruntime timing of an ONNX model, the peer of `sheepdog bench`.

usage: onnxruntime_peer.py MODEL.onnx --batch N --runs R --threads T [--size S --golden DIR, both unused]

Prints one JSON line: {"peer": "onnxruntime X.Y (CPU, T threads)", "median_ms": ...}
The median covers one batch of N inputs; an export with a fixed batch of 1
(both shared models) runs the N inputs one after another, as a caller of
that file would have to.
"""
import argparse
import json
import statistics
import sys

from peer_timing import time_batches

try:
    import numpy as np
    import onnxruntime as ort
except ImportError as e:  # the caller reports the peer as unavailable
    print(json.dumps({"error": f"onnxruntime not installed ({e}); pip install onnxruntime numpy"}))
    sys.exit(0)

p = argparse.ArgumentParser()
p.add_argument("model")
p.add_argument("--batch", type=int, default=1)
p.add_argument("--runs", type=int, default=10)
p.add_argument("--threads", type=int, default=2)
# Taken for the same command line as openvino_peer.py; an ONNX file brings its own size.
p.add_argument("--size", type=int, default=None)
p.add_argument("--golden", default=None)
a = p.parse_args()

opts = ort.SessionOptions()
opts.intra_op_num_threads = a.threads
opts.inter_op_num_threads = 1
sess = ort.InferenceSession(a.model, opts, providers=["CPUExecutionProvider"])
inp = sess.get_inputs()[0]
shape = [d if isinstance(d, int) and d > 0 else 1 for d in inp.shape]
fixed_batch = shape[0]
per_call = a.batch if fixed_batch == a.batch else fixed_batch
calls = max(1, a.batch // per_call)
shape[0] = per_call
x = np.random.default_rng(0).random(shape, dtype=np.float32)

def once():
    for _ in range(calls):
        sess.run(None, {inp.name: x})

times = time_batches(once, a.runs)
print(json.dumps({"peer": f"onnxruntime {ort.__version__} (CPU, {a.threads} threads)", "median_ms": statistics.median(times), "calls_per_batch": calls}))
