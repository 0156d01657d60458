#!/usr/bin/env python3
"""Coordinate search of the camera tracker's settings on the TUNING frames only.

usage: scripts/tune_box_tracker.py SHEEPDOG_BIN DUMP.json GT.txt [--held-out-from 100] [--rounds 2] [--out best.toml]

Runs `sheepdog eval mot --detections DUMP --no-peer --held-out-from F --json`
once per candidate and scores it by the tuning split only (frames < F):
IDF1 + MOTA there. The tracker is online (frame t's output depends on frames
<= t), so the tuning split's figures depend on frames < F alone; the held-out
frames are never read by the objective. Prints every trial and writes the
best settings as TOML.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

# Candidate values per setting, searched one setting at a time, in this order.
GRID = {
    "appearance_weight": [0.5, 0.6, 0.7, 0.8, 0.9, 0.98],
    "max_cosine_distance": [0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5],
    "max_cost": [0.4, 0.5, 0.6, 0.7, 0.8, 0.9],
    "gate_chi2": [5.99, 9.4877, 13.28, 20.0, 40.0],
    "high_score": [0.4, 0.5, 0.6, 0.7],
    "new_track_score": [0.4, 0.5, 0.6, 0.7, 0.8],
    "low_score": [0.1, 0.25],
    "n_init": [1, 2, 3],
    "max_age_frames": [10, 20, 30, 50, 80, 120],
    "min_iou_low": [0.3, 0.4, 0.5, 0.6],
    "min_iou_unconfirmed": [0.2, 0.3, 0.4, 0.5, 0.7],
    "ema_momentum": [0.0, 0.5, 0.8, 0.9, 0.95],
    "gallery_size": [0, 1, 10, 30, 100],
    "feature_max_overlap": [0.0, 0.1, 0.2, 0.3, 0.5, 1.0],
    "measurement_std": [0.02, 0.05, 0.1],
    "accel_std": [0.2, 0.5, 1.0, 2.0],
    "size_accel_std": [0.05, 0.1, 0.3],
    "initial_velocity_std": [0.3, 1.0, 2.0],
    "nsa_floor": [0.1, 0.5, 1.0],
    "coast_output_frames": [0, 1, 2, 3, 5, 8],
    "coast_min_hits": [3, 5, 10, 20],
}


def toml_of(cfg):
    return "".join(f"{k} = {json.dumps(v)}\n" for k, v in cfg.items())


def score(binary, dump, gt, held, cfg):
    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as f:
        f.write(toml_of(cfg))
        path = f.name
    try:
        out = subprocess.run(
            [binary, "eval", "mot", "--dir", os.path.dirname(gt) or ".", "--gt", gt, "--detections", dump, "--no-peer", "--held-out-from", str(held), "--tracker", path, "--json"],
            capture_output=True, text=True, check=True,
        ).stdout
    finally:
        os.unlink(path)
    tune = json.loads(out)["splits"]["tuning"]["scores"]
    return tune["idf1"] + tune["mota"], tune


def main():
    p = argparse.ArgumentParser()
    p.add_argument("binary")
    p.add_argument("dump")
    p.add_argument("gt")
    p.add_argument("--held-out-from", type=int, default=100)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--out", default="best.toml")
    a = p.parse_args()
    best = {}
    best_score, t = score(a.binary, a.dump, a.gt, a.held_out_from, best)
    print(f"defaults: {best_score:.4f} idf1 {t['idf1']:.4f} mota {t['mota']:.4f}", flush=True)
    for r in range(a.rounds):
        changed = False
        for key, values in GRID.items():
            for v in values:
                if best.get(key) == v:
                    continue
                cand = dict(best, **{key: v})
                s, t = score(a.binary, a.dump, a.gt, a.held_out_from, cand)
                print(f"round {r} {key}={v}: {s:.4f} idf1 {t['idf1']:.4f} mota {t['mota']:.4f} sw {t['id_switches']}", flush=True)
                if s > best_score + 1e-9:
                    best_score, best, changed = s, cand, True
            print(f"  best so far {best_score:.4f}: {best}", flush=True)
        if not changed:
            break
    with open(a.out, "w") as f:
        f.write(toml_of(best))
    print(json.dumps({"objective": best_score, "settings": best}))


if __name__ == "__main__":
    sys.exit(main())
