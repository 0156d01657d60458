#!/usr/bin/env python3
"""The reference MOT metrics on MOTChallenge files: py-motmetrics for CLEAR MOT
and IDF1, TrackEval for HOTA; the peer `sheepdog_perception::mot_metrics` is
checked against.

usage: mot_metrics_peer.py GT.txt HYP.txt

Ground-truth rows with confidence 0 are regions left out of scoring: they are
removed, and so is every hypothesis box matched to one of them in its frame
(Hungarian on IoU >= 0.5), as TrackEval's MOTChallenge preprocessing does with
distractors. Prints one JSON object.
"""
import json
import sys

try:
    import numpy as np

    # py-motmetrics 1.4.0 (the newest release) still calls np.asfarray, which
    # NumPy 2 removed: the same conversion, restored for it.
    if not hasattr(np, "asfarray"):
        np.asfarray = lambda a, dtype=float: np.asarray(a, dtype=dtype)
    import motmetrics as mm
    import trackeval
    from scipy.optimize import linear_sum_assignment
except ImportError as e:
    print(json.dumps({"error": f"{e}; pip install motmetrics trackeval"}))
    sys.exit(0)

THRESHOLD = 0.5


def load(path):
    rows = []
    for line in open(path):
        f = line.strip().split(",")
        if len(f) < 6:
            continue
        conf = float(f[6]) if len(f) > 6 else 1.0
        rows.append((int(float(f[0])), int(float(f[1])), *map(float, f[2:6]), conf))
    return rows


def iou_xywh(a, b):
    return 1.0 - mm.distances.iou_matrix(np.atleast_2d(a), np.atleast_2d(b), max_iou=1.0)


def drop_ignored(gt, hyp):
    frames = {}
    for r in gt:
        if r[6] == 0:
            frames.setdefault(r[0], []).append(r[2:6])
    kept = []
    by_frame = {}
    for r in hyp:
        by_frame.setdefault(r[0], []).append(r)
    for frame, rows in sorted(by_frame.items()):
        regions = frames.get(frame, [])
        drop = set()
        if regions:
            ious = iou_xywh([r[2:6] for r in rows], regions)
            score = np.where(ious >= THRESHOLD, ious, 0.0)
            for i, j in zip(*linear_sum_assignment(-score)):
                if ious[i, j] >= THRESHOLD:
                    drop.add(i)
        kept += [r for i, r in enumerate(rows) if i not in drop]
    return [r for r in gt if r[6] != 0], kept


def frames_of(gt, hyp):
    out = {}
    for r in gt:
        out.setdefault(r[0], ([], []))[0].append(r)
    for r in hyp:
        out.setdefault(r[0], ([], []))[1].append(r)
    return sorted(out.items())


def clear_and_identity(frames):
    acc = mm.MOTAccumulator(auto_id=False)
    for frame, (g, h) in frames:
        d = mm.distances.iou_matrix([r[2:6] for r in g], [r[2:6] for r in h], max_iou=THRESHOLD) if g and h else np.empty((len(g), len(h)))
        acc.update([r[1] for r in g], [r[1] for r in h], d, frameid=frame)
    names = ["mota", "motp", "idf1", "idtp", "idfp", "idfn", "recall", "precision", "num_switches", "num_misses", "num_false_positives", "num_detections", "num_objects"]
    s = mm.metrics.create().compute(acc, metrics=names, name="seq")
    return {k: float(s[k].iloc[0]) for k in names}


def hota(frames):
    gt_ids = sorted({r[1] for _, (g, _) in frames for r in g})
    hyp_ids = sorted({r[1] for _, (_, h) in frames for r in h})
    gi = {v: k for k, v in enumerate(gt_ids)}
    hi = {v: k for k, v in enumerate(hyp_ids)}
    data = {"gt_ids": [], "tracker_ids": [], "similarity_scores": [], "num_gt_ids": len(gt_ids), "num_tracker_ids": len(hyp_ids), "num_gt_dets": 0, "num_tracker_dets": 0, "num_timesteps": len(frames)}
    for _, (g, h) in frames:
        data["gt_ids"].append(np.array([gi[r[1]] for r in g], dtype=int))
        data["tracker_ids"].append(np.array([hi[r[1]] for r in h], dtype=int))
        sim = iou_xywh([r[2:6] for r in g], [r[2:6] for r in h]) if g and h else np.zeros((len(g), len(h)))
        data["similarity_scores"].append(sim)
        data["num_gt_dets"] += len(g)
        data["num_tracker_dets"] += len(h)
    res = trackeval.metrics.HOTA().eval_sequence(data)
    return {"hota": float(np.mean(res["HOTA"])), "deta": float(np.mean(res["DetA"])), "assa": float(np.mean(res["AssA"]))}


gt, hyp = drop_ignored(load(sys.argv[1]), load(sys.argv[2]))
frames = frames_of(gt, hyp)
out = clear_and_identity(frames)
out.update(hota(frames))
out["frames"] = len(frames)
out["peer"] = f"py-motmetrics {mm.__version__}, TrackEval {getattr(trackeval, '__version__', '')}".strip()
print(json.dumps(out))
