"""A gait's per-cycle motion covariance, propagated from the measured transition primitives.

One gait cycle is the chain of its transitions s0 -> s1 -> ... -> s0; each transition's motion is
Gaussian (the per-edge mean and trial-to-trial covariance learned from the Euler-cycle
experiments, ``terresoro.primitives.learn``) and independent of the others. The cycle's motion is
the SE(2) composition of the chain, and its covariance follows to first order:

    p_{k+1} = p_k (+) e_k,   S_{k+1} = Jp S_k Jp^T + Je S_e Je^T,

with Jp, Je the Jacobians of the composition at the mean (Jp = [[1, 0, -s ex - c ey],
[0, 1, c ex - s ey], [0, 0, 1]], Je = the rotation by theta_k): spread.compose_cov, the same
step the planner chains along a plan. The result is over (dx_cm, dy_cm, dtheta_deg), the gait
library's units.

Used once to fill the covariances of gaits/reference.json (the authors measured the gaits'
means, not their spread):

    .venv/bin/python -m terresoro.plan.gait_covariance [--primitives data/primitives/terresoro-ns.csv]
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from terresoro.gaitlib import DEFAULT_LIBRARY
from terresoro.outfile import atomic_write
from terresoro.primitives import EdgeModel, cycle_edges, learn, read_many

from .spread import compose_cov

REPO = Path(__file__).resolve().parents[3]
DEFAULT_PRIMITIVES = REPO / "data" / "primitives" / "terresoro-ns.csv"
_TO_DEG = np.diag([1.0, 1.0, 180.0 / math.pi])


def cycle_covariance(states, model: EdgeModel) -> tuple[np.ndarray, np.ndarray]:
    """(mean (dx_cm, dy_cm, dtheta_rad), covariance 3x3 over (dx_cm, dy_cm, dtheta_deg))."""
    pose, cov = np.zeros(3), np.zeros((3, 3))
    for e in cycle_edges(states):
        pose, cov = compose_cov(pose, cov, model.mean[e], model.cov[e])
    return pose, _TO_DEG @ cov @ _TO_DEG


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Fill a gait library's covariances from primitives.")
    ap.add_argument("--library", default=str(DEFAULT_LIBRARY))
    ap.add_argument("--primitives", nargs="+", default=[str(DEFAULT_PRIMITIVES)])
    args = ap.parse_args(argv)
    model = learn(read_many(args.primitives))
    path = Path(args.library)
    doc = json.loads(path.read_text())
    for g in doc["gaits"]:
        _, cov = cycle_covariance(g["states"], model)
        g["covariance"] = np.round(cov, 6).tolist()
    sources = ", ".join(Path(p).name for p in args.primitives)
    note = (f" Covariances: first-order propagation of the per-transition trial covariances of"
            f" {sources} through one cycle's SE(2) chain (terresoro.plan.gait_covariance).")
    if "Covariances:" not in doc.get("provenance", ""):
        doc["provenance"] = doc.get("provenance", "") + note
    atomic_write(path, json.dumps(doc, indent=2) + "\n")
    print(f"wrote covariances of {len(doc['gaits'])} gaits to {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
