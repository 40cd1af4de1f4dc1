#!/usr/bin/env python3
"""small_gicp (Koide 2024) vs estimate-sensors' ICP matchers on the same 2-D scan pairs.

Runs `cargo run --release -p estimate-sensors --example icp_pairs [--sim]`, which prints our
results, our time per match and the exact input points; then aligns the same pairs with
small_gicp's point-to-point ICP and GICP (2-D points lifted to z = 0; the z axis is unobservable,
so GICP's covariances are regularised by small_gicp's plane normalisation) and reports:
  * real pairs (Intel excerpt, no ground truth): A->B vs B->A inverse consistency, and the
    difference between our PL-ICP and each small_gicp result;
  * simulated pairs (truth known): error vs truth;
  * time per match and the ratio small_gicp / ours (single thread each).
Usage: python3 bench/small_gicp_vs_icp.py   (pip install small-gicp)
"""
import json
import math
import subprocess
import time

import numpy as np
import small_gicp


def run_ours(sim):
    cmd = ["cargo", "run", "--release", "-q", "-p", "estimate-sensors", "--example", "icp_pairs", "--"]
    if sim:
        cmd.append("--sim")
    return json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)


def se2_of(T):
    return np.array([T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])])


def compose_err(a, b):
    """|translation|, |angle| of SE2 a*b (a, b as [x, y, th])."""
    c, s = math.cos(a[2]), math.sin(a[2])
    x = a[0] + c * b[0] - s * b[1]
    y = a[1] + s * b[0] + c * b[1]
    th = math.atan2(math.sin(a[2] + b[2]), math.cos(a[2] + b[2]))
    return math.hypot(x, y), abs(th)


def inv(a):
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-(c * a[0] + s * a[1]), -(-s * a[0] + c * a[1]), -a[2]])


def to3(p):
    p = np.asarray(p, dtype=np.float64)
    return np.hstack([p, np.zeros((len(p), 1))])


def theirs(ref, cur, kind):
    t0 = time.perf_counter()
    r = small_gicp.align(to3(ref), to3(cur), registration_type=kind, downsampling_resolution=0.01,
                         max_correspondence_distance=1.0, num_threads=1)
    dt = time.perf_counter() - t0
    return se2_of(r.T_target_source), dt, r.converged


def main():
    for sim in (False, True):
        d = run_ours(sim)
        name = "simulated 360-beam room (truth)" if sim else "Intel excerpt, consecutive pairs"
        print(f"\n== {name}: {len(d['inputs'])} pairs ==")
        ours = d["matchers"]
        pl = ours["point_to_line"]["pairs"]
        for kind in ("ICP", "GICP"):
            times, cons, diffs, terrs = [], [], [], []
            for i, inp in enumerate(d["inputs"]):
                f, tf, _ = theirs(inp["reference"], inp["current"], kind)
                g, tg, _ = theirs(inp["current"], inp["reference"], kind)
                times += [tf, tg]
                cons.append(compose_err(f, g))
                if pl[i]["ok"]:
                    diffs.append(compose_err(inv(np.array(pl[i]["fwd"])), f))
                if inp["truth"] is not None:
                    terrs.append(compose_err(inv(np.array(inp["truth"])), f))
            t = np.mean(times)
            print(f"small_gicp {kind:4s}: {1e3 * t:.3f} ms/match; consistency max {max(c[0] for c in cons):.4f} m "
                  f"{math.degrees(max(c[1] for c in cons)):.3f}°; vs our PL-ICP max {max(x[0] for x in diffs):.4f} m "
                  f"{math.degrees(max(x[1] for x in diffs)):.3f}°"
                  + (f"; vs truth max {max(e[0] for e in terrs):.4f} m {math.degrees(max(e[1] for e in terrs)):.3f}°"
                     if terrs else ""))
            for m, v in ours.items():
                ok = [p for p in v["pairs"] if p["ok"]]
                print(f"   time ratio small_gicp {kind} / ours {m}: {t / v['seconds_per_match']:.2f}")
        for m, v in ours.items():
            ok = [p for p in v["pairs"] if p["ok"]]
            line = (f"ours {m}: {1e3 * v['seconds_per_match']:.3f} ms/match; {len(ok)}/{len(v['pairs'])} ok; "
                    f"consistency max {max(p['consistency'][0] for p in ok):.4f} m "
                    f"{math.degrees(max(p['consistency'][1] for p in ok)):.3f}°")
            if ok and ok[0]["truth_error"] is not None:
                line += (f"; vs truth max {max(p['truth_error'][0] for p in ok):.4f} m "
                         f"{math.degrees(max(p['truth_error'][1] for p in ok)):.3f}°")
            print(line)


if __name__ == "__main__":
    main()
