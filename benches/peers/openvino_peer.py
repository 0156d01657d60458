#!/usr/bin/env python3
"""OpenVINO timing of a network, the second peer of `sheepdog bench`.

usage: openvino_peer.py MODEL --batch N --runs R --threads T [--size S] [--golden DIR]

MODEL is an ONNX file (read as it is) or YOLOv8n's safetensors (the
Ultralytics graph rebuilt here with OpenVINO's opset, decode included, so
that the peer computes what `sheepdog bench detect` times: network, DFL
decode and class sigmoid). Compiled for the CPU with the f32 inference
precision hint, latency mode, T threads.

Before timing a rebuilt YOLOv8n the script checks it against the shared
float64 golden (`golden/yolov8n-bus-*`, relative L2 error under 1e-3 as the
golden README asks of any float32 implementation) and refuses to time a
network that does not match it.

Prints one JSON line: {"peer": "openvino X (CPU, f32, T threads)", "median_ms": ...}
or {"error": "..."} when OpenVINO is missing or the model cannot be built.
"""
import argparse
import json
import os
import statistics
import struct
import sys

from peer_timing import time_batches

try:
    import numpy as np
    import openvino as ov
    import openvino.opset13 as ops
except ImportError as e:  # the caller reports the peer as unavailable
    print(json.dumps({"error": f"openvino not installed ({e}); pip install openvino numpy"}))
    sys.exit(0)


def read_safetensors(path):
    """name -> float32 array (the format: u64 header length, JSON header, data)."""
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        data = f.read()
    out = {}
    for name, t in header.items():
        if name == "__metadata__":
            continue
        if t["dtype"] != "F32":
            raise ValueError(f"{path}: tensor {name} is {t['dtype']}, only F32 is read")
        a, b = t["data_offsets"]
        out[name] = np.frombuffer(data[a:b], dtype=np.float32).reshape(t["shape"])
    return out


class Yolov8:
    """The Ultralytics yolov8.yaml graph over fused (conv + bias) weights,
    as engine/src/models/yolov8.rs records it."""

    def __init__(self, w):
        self.w = w

    def conv(self, x, prefix, stride=1, act=True):
        wk = self.w[f"{prefix}.conv.weight"] if act else self.w[f"{prefix}.weight"]
        bk = self.w[f"{prefix}.conv.bias"] if act else self.w[f"{prefix}.bias"]
        p = wk.shape[2] // 2
        y = ops.convolution(x, ops.constant(wk), [stride, stride], [p, p], [p, p], [1, 1])
        y = ops.add(y, ops.constant(bk.reshape(1, -1, 1, 1)))
        return ops.swish(y) if act else y

    def c2f(self, x, prefix, shortcut):
        y = self.conv(x, f"{prefix}.cv1")
        half = self.w[f"{prefix}.cv1.conv.weight"].shape[0] // 2
        a, last = ops.split(y, ops.constant(np.int64(1)), 2).outputs()
        parts = [a, last]
        i = 0
        while f"{prefix}.m.{i}.cv1.conv.weight" in self.w:
            m = f"{prefix}.m.{i}"
            z = self.conv(self.conv(last, f"{m}.cv1"), f"{m}.cv2")
            last = ops.add(last, z) if shortcut else z
            parts.append(last)
            i += 1
        assert half * 2 == self.w[f"{prefix}.cv1.conv.weight"].shape[0]
        return self.conv(ops.concat(parts, 1), f"{prefix}.cv2")

    def sppf(self, x, prefix):
        x = self.conv(x, f"{prefix}.cv1")
        parts = [x]
        for _ in range(3):
            parts.append(ops.max_pool(parts[-1], [1, 1], [1, 1], [2, 2], [2, 2], [5, 5]).output(0))
        return self.conv(ops.concat(parts, 1), f"{prefix}.cv2")

    def up(self, x):
        attrs = {"mode": "nearest", "shape_calculation_mode": "scales", "coordinate_transformation_mode": "asymmetric", "nearest_mode": "floor"}
        return ops.interpolate(x, ops.constant(np.array([2.0, 2.0], np.float32)), attrs["mode"], attrs["shape_calculation_mode"],
                               axes=ops.constant(np.array([2, 3], np.int64)),
                               coordinate_transformation_mode=attrs["coordinate_transformation_mode"], nearest_mode=attrs["nearest_mode"])

    def detect(self, feats, size, batch):
        nc = self.w["model.22.cv3.0.2.weight"].shape[0]
        reg = self.w["model.22.cv2.0.2.weight"].shape[0] // 4
        dfl = self.w["model.22.dfl.conv.weight"].reshape(1, 1, reg, 1)
        levels, anchors, strides = [], [], []
        for i, (f, s) in enumerate(zip(feats, (8, 16, 32))):
            b, c = f, f
            for j in range(3):
                b = self.conv(b, f"model.22.cv2.{i}.{j}", act=j < 2)
                c = self.conv(c, f"model.22.cv3.{i}.{j}", act=j < 2)
            g = size // s
            levels.append(ops.reshape(ops.concat([b, c], 1), ops.constant(np.array([batch, 4 * reg + nc, g * g], np.int64)), False))
            gy, gx = np.meshgrid(np.arange(g) + 0.5, np.arange(g) + 0.5, indexing="ij")
            anchors.append(np.stack([gx.ravel(), gy.ravel()]))
            strides.append(np.full(g * g, s))
        x = ops.concat(levels, 2)  # [N, 4*reg + nc, A]
        box, cls = ops.variadic_split(x, ops.constant(np.int64(1)), ops.constant(np.array([4 * reg, nc], np.int64))).outputs()
        a = box.get_partial_shape()[2].get_length()
        box = ops.reshape(box, ops.constant(np.array([batch, 4, reg, a], np.int64)), False)
        dist = ops.reduce_sum(ops.multiply(ops.softmax(box, 2), ops.constant(dfl.astype(np.float32))), ops.constant(np.int64(2)), False)  # [N, 4, A]
        lt, rb = ops.split(dist, ops.constant(np.int64(1)), 2).outputs()
        anc = ops.constant(np.concatenate(anchors, 1)[None].astype(np.float32))
        st = ops.constant(np.concatenate(strides)[None, None].astype(np.float32))
        x1y1, x2y2 = ops.subtract(anc, lt), ops.add(anc, rb)
        c = ops.multiply(ops.multiply(ops.add(x1y1, x2y2), ops.constant(np.float32(0.5))), st)
        wh = ops.multiply(ops.subtract(x2y2, x1y1), st)
        return ops.concat([c, wh, ops.sigmoid(cls)], 1)  # [N, 4 + nc, A]

    def model(self, size, batch):
        x = ops.parameter([batch, 3, size, size], ov.Type.f32, name="images")
        y = self.conv(x, "model.0", 2)
        y = self.conv(y, "model.1", 2)
        y = self.c2f(y, "model.2", True)
        y = self.conv(y, "model.3", 2)
        p3 = self.c2f(y, "model.4", True)
        y = self.conv(p3, "model.5", 2)
        p4 = self.c2f(y, "model.6", True)
        y = self.conv(p4, "model.7", 2)
        y = self.c2f(y, "model.8", True)
        p5 = self.sppf(y, "model.9")
        n12 = self.c2f(ops.concat([self.up(p5), p4], 1), "model.12", False)
        out3 = self.c2f(ops.concat([self.up(n12), p3], 1), "model.15", False)
        out4 = self.c2f(ops.concat([self.conv(out3, "model.16", 2), n12], 1), "model.18", False)
        out5 = self.c2f(ops.concat([self.conv(out4, "model.19", 2), p5], 1), "model.21", False)
        return ov.Model([self.detect([out3, out4, out5], size, batch)], [x], "yolov8")


def golden_check(core, model_path, golden_dir, threads):
    """Relative L2 error of the rebuilt YOLOv8n on the shared bus input."""
    from PIL import Image
    png = os.path.join(golden_dir, "yolov8n-bus-input640.png")
    ref_path = os.path.join(golden_dir, "yolov8n-bus-output.safetensors")
    if not (os.path.exists(png) and os.path.exists(ref_path)):
        raise FileNotFoundError(f"golden files missing under {golden_dir}")
    x = (np.asarray(Image.open(png).convert("RGB"), dtype=np.float32) / 255.0).transpose(2, 0, 1)[None].copy()
    ref = read_safetensors(ref_path)["output"].reshape(-1)
    m = Yolov8(read_safetensors(model_path)).model(640, 1)
    out = core.compile_model(m, "CPU", config(threads))(x)[0].reshape(-1)
    return float(np.linalg.norm(out - ref) / np.linalg.norm(ref))


def config(threads):
    return {"INFERENCE_PRECISION_HINT": "f32", "INFERENCE_NUM_THREADS": str(threads), "PERFORMANCE_HINT": "LATENCY", "NUM_STREAMS": "1"}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("model")
    p.add_argument("--batch", type=int, default=1)
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--size", type=int, default=640)
    p.add_argument("--golden", default=None, help="the shared golden/ folder (YOLOv8n check)")
    a = p.parse_args()
    core = ov.Core()
    per_call, calls = a.batch, 1
    if a.model.endswith(".safetensors"):
        golden = a.golden or os.path.join(os.environ.get("SHEEPDOG_SHARED", "../shared"), "golden")
        err = golden_check(core, a.model, golden, a.threads)
        if not err < 1e-3:
            print(json.dumps({"error": f"rebuilt YOLOv8n is off the golden: relative L2 error {err:.2e}"}))
            return
        model = Yolov8(read_safetensors(a.model)).model(a.size, a.batch)
    else:
        err = None
        model = core.read_model(a.model)
        shape = [d.get_length() if d.is_static else 1 for d in model.inputs[0].get_partial_shape()]
        # An export with a fixed batch of 1 runs the N inputs one after another,
        # as a caller of that file would have to (the onnxruntime peer does the same).
        if shape[0] != a.batch:
            per_call, calls = shape[0], max(1, a.batch // shape[0])
    compiled = core.compile_model(model, "CPU", config(a.threads))
    shape = list(compiled.inputs[0].get_shape())
    x = np.random.default_rng(0).random(shape, dtype=np.float32)
    req = compiled.create_infer_request()

    def once():
        for _ in range(calls):
            req.infer({0: x})

    times = time_batches(once, a.runs)
    row = {"peer": f"openvino {ov.__version__.split('-')[0]} (CPU, f32, {a.threads} threads)", "median_ms": statistics.median(times), "min_ms": min(times), "calls_per_batch": calls}
    if err is not None:
        row["golden_rel_l2"] = err
    print(json.dumps(row))


if __name__ == "__main__":
    try:
        main()
    except Exception as e:  # one JSON line whatever happens: the caller names the peer unavailable
        print(json.dumps({"error": f"openvino peer failed: {type(e).__name__}: {e}"}))
