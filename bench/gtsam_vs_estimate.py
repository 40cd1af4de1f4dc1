#!/usr/bin/env python3
"""GTSAM Levenberg-Marquardt vs estimate-graph's, on the same g2o files in the same run.

Solve time only (GTSAM: optimiser construction + optimize(); estimate: the `seconds` of the
report, from the problem's construction (ordering, symbolic factorisation) to the end), best of
--repeat runs in one process for both (so both are measured warm), from the same initial values:
the file's vertices, or odometry composition for files without vertices. GTSAM runs with its
default LevenbergMarquardtParams and a tight prior on the first pose (as data/g2o/README.md's
reference costs); estimate with LmParams::default() (tighter tolerances than GTSAM's 1e-5, so it
often runs more iterations and reaches a lower cost).

    pip install gtsam
    python3 bench/gtsam_vs_estimate.py [--repeat 3] [FILE.g2o ...]

Optional, not part of CI.
"""
import argparse
import json
import os
import subprocess
import sys
import time

import gtsam

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATASETS = ["intel", "MIT", "CSAIL", "manhattan", "kitti_05", "sphere2500",
            "parking-garage", "smallGrid3D", "tinyGrid3D"]


def is_3d(path):
    with open(path) as f:
        for line in f:
            if line.startswith(("VERTEX_SE3", "EDGE_SE3")):
                return True
            if line.startswith(("VERTEX_SE2", "EDGE_SE2")):
                return False
    return False


def odometry_initial(graph, three_d):
    """Compose the odometry factors i -> i+1 from the identity at pose 0."""
    values = gtsam.Values()
    odo = {}
    for i in range(graph.size()):
        f = graph.at(i)
        keys = f.keys()
        if len(keys) == 2 and keys[1] == keys[0] + 1:
            odo.setdefault(keys[0], f.measured())
    pose = gtsam.Pose3() if three_d else gtsam.Pose2()
    k = min(odo) if odo else 0
    values.insert(k, pose)
    while k in odo:
        pose = pose.compose(odo[k])
        k += 1
        values.insert(k, pose)
    return values


def gtsam_run(path, repeat):
    three_d = is_3d(path)
    graph, initial = gtsam.readG2o(path, three_d)
    if initial.size() == 0:
        initial = odometry_initial(graph, three_d)
    first = min(initial.keys())
    if three_d:
        prior = gtsam.PriorFactorPose3(first, initial.atPose3(first),
                                       gtsam.noiseModel.Isotropic.Sigma(6, 1e-6))
    else:
        prior = gtsam.PriorFactorPose2(first, initial.atPose2(first),
                                       gtsam.noiseModel.Isotropic.Sigma(3, 1e-6))
    graph.add(prior)
    best, result, iters = float("inf"), None, 0
    for _ in range(repeat):
        params = gtsam.LevenbergMarquardtParams()
        t = time.perf_counter()
        opt = gtsam.LevenbergMarquardtOptimizer(graph, initial, params)
        result = opt.optimize()
        best = min(best, time.perf_counter() - t)
        iters = opt.iterations()
    return best, graph.error(result), iters


def estimate_binary():
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "estimate-graph",
                    "--example", "optimize_g2o"], cwd=ROOT, check=True)
    return os.path.join(target, "release", "examples", "optimize_g2o")


def estimate_run(binary, path, repeat):
    """Best of `repeat` solves in one process (the file named `repeat` times), as GTSAM's
    best of `repeat` runs in this process: both warm."""
    out = subprocess.run([binary, "--json"] + [path] * repeat, capture_output=True, text=True,
                         check=True)
    best, cost, iters = float("inf"), None, 0
    for line in out.stdout.strip().splitlines():
        r = json.loads(line)
        best = min(best, r["seconds"])
        cost, iters = r["final_cost"], r["iterations"]
    return best, cost, iters


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("files", nargs="*")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    files = args.files or [os.path.join(ROOT, "data", "g2o", f"{d}.g2o") for d in DATASETS]
    binary = estimate_binary()
    print(f"{'dataset':>15} | {'estimate ms':>11} {'iters':>5} {'cost':>14} | "
          f"{'GTSAM ms':>9} {'iters':>5} {'cost':>14} | {'ratio':>6}")
    print("-" * 96)
    for path in files:
        name = os.path.splitext(os.path.basename(path))[0]
        et, ec, ei = estimate_run(binary, path, args.repeat)
        gt, gc, gi = gtsam_run(path, args.repeat)
        print(f"{name:>15} | {1e3 * et:11.3f} {ei:5d} {ec:14.7f} | {1e3 * gt:9.3f} {gi:5d} "
              f"{gc:14.7f} | {et / gt:6.2f}")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
