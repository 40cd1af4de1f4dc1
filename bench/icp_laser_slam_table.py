#!/usr/bin/env python3
"""Raw odometry vs laser odometry vs laser SLAM on the Freiburg logs (Kümmerle et al. 2009 metric).

For each log (intel, aces, mit-csail):
  * raw odometry: the wheel-odometry pose at each scan (latest ODOM at or before the scan stamp, the
    zero-order hold the laser sensors use; for mit-csail the pose inside each FLASER line), written
    as TUM to out/<log>_raw_odometry.tum;
  * laser odometry: examples/pipelines/<log>_laser_slam.toml with loop closures disabled
    (scan-to-local-map PL-ICP only), out/<log>_laser_odometry_lo.tum;
  * laser SLAM: the pipeline as committed, out/<log>_laser_slam.tum;
each evaluated with `estimate eval-relations --json` against data/laser_2d/<log>/<log>.relations,
next to the graph-SLAM values Kümmerle et al. (2009) publish for these logs.
Usage: python3 bench/icp_laser_slam_table.py [intel aces mit_csail]   (builds --release first,
unless ESTIMATE_BIN names a built `estimate` binary)

Measured (2026-12-14, release build; each row as this script computes it, rows run one at a time
with the same binary: `cargo build --release --bin estimate`, then
`ESTIMATE_BIN=$CARGO_TARGET_DIR/release/estimate python3 bench/icp_laser_slam_table.py`):

| log | trajectory | trans [m] | rot [deg] | relations used |
|---|---|---|---|---|
| intel | raw odometry | 7.375 ± 14.346 | 39.31 ± 53.71 | 2984 |
| intel | laser odometry (scan-to-map) | 2.942 ± 4.575 | 16.75 ± 28.65 | 2984 |
| intel | laser SLAM (loop closures) | 0.039 ± 0.077 | 0.58 ± 1.53 | 2984 |
| aces | raw odometry | 0.549 ± 2.675 | 2.32 ± 6.43 | 1279 |
| aces | laser odometry (scan-to-map) | 0.484 ± 2.150 | 1.31 ± 4.24 | 1279 |
| aces | laser SLAM (loop closures) | 0.354 ± 1.267 | 0.53 ± 1.10 | 1279 |
| mit_csail | raw odometry | 1.681 ± 5.292 | 5.07 ± 8.24 | 1172 |
| mit_csail | laser odometry (scan-to-map) | 0.345 ± 1.072 | 1.21 ± 3.34 | 1172 |
| mit_csail | laser SLAM (loop closures) | 0.081 ± 0.155 | 0.51 ± 1.20 | 1172 |
| mit_csail | laser SLAM, closures decided by GNC (2026-12-15) | 0.039 ± 0.069 | 0.46 ± 1.16 | 1172 |
| aces | laser SLAM, MIT's checks + GNC (2026-12-15) | 0.096 ± 0.409 | 0.44 ± 0.72 | 1279 |
| intel | laser SLAM, MIT's checks + GNC (2026-12-15) | 0.016 ± 0.026 | 0.40 ± 1.50 | 2984 |
| intel | Kümmerle et al. 2009, graph SLAM | 0.031 ± 0.026 | 1.30 ± 4.70 |  |
| aces | Kümmerle et al. 2009, graph SLAM | 0.044 ± 0.044 | 0.40 ± 0.40 |  |
| mit_csail | Kümmerle et al. 2009, graph SLAM | 0.004 ± 0.009 | 0.05 ± 0.08 |  |

Before (the merge of 9355246, anchored odometry guesses on every log, 3 closure candidates at
70 % inliers / 5 cm RMS): Intel SLAM 0.718 m, ACES laser odometry 0.61 m, MIT-CSAIL laser
odometry 0.345 m and SLAM 0.244 m; main before that: Intel SLAM 0.088 m, ACES laser odometry
0.484 and SLAM 0.354 m, MIT-CSAIL laser odometry 1.99 and SLAM 1.70 m. Most of the remaining
error is in the long relations (loop closures, > 60 s apart): on MIT-CSAIL the 1 071 short
relations have 0.05 m mean error, the 101 long ones 0.42 m. Tried on the loop closures and not
kept: a Cauchy kernel (c = 1) on the final solve's closures (MIT-CSAIL 0.376 m), a degeneracy
ratio of 1e-3 in the verification ICP (0.237 m; with the relaxed acceptance 0.080 ± 0.214 m),
8 candidates at 50 % / 10 cm (0.175 m: wrong closures); the MIT-CSAIL acceptance (5 candidates,
60 %, 8 cm) on ACES gave 0.493 m (116 closures accepted instead of 36) and on Intel 1.230 m
(1 246 instead of 780: wrong closures), so ACES and Intel keep 3 candidates at 70 % / 5 cm.

Closure consistency (2026-12-15, `loop_closure.consistency = "gnc"`: the verified closures are
decided jointly by GNC-TLS over the keyframe graph's closure edges, odometry a known inlier,
Yang et al. 2020; rejected closures get weight 0 in the keyframe graph and in the backend):
MIT-CSAIL with its acceptance (5 candidates, 60 %, 8 cm) 0.039 ± 0.069 m, 0.46 ± 1.16 deg
(181 closures verified, 47 rejected; "none" 0.081 m), wall 587 s; ACES with the same checks
0.096 ± 0.409 m, 0.44 ± 0.72 deg (196 verified, 22 rejected; without GNC 0.493 m), wall 1469 s
(both on the loaded 2-core machine, several runs in parallel); Intel with the same checks
0.016 ± 0.026 m, 0.40 ± 1.50 deg (1650 verified, 131 rejected; without GNC 1.230 m), wall 413 s
(sharing the 2 cores with a test build). The three pipelines now use these same settings.
"""
import json
import math
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ENV = dict(os.environ)
# ESTIMATE_BIN: a prebuilt binary (skips the release build).
BIN = [os.environ.get("ESTIMATE_BIN") or os.path.join(
    os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "release", "estimate")]
# Kümmerle et al. (2009), "On measuring the accuracy of SLAM algorithms", graph-SLAM column
# (trans [m] mean ± std, rot [deg] mean ± std). The translational values agree with the table
# as a secondary source quotes it (scan matching / RBPF / graph mapping: Intel 0.031 ± 0.026,
# ACES 0.044 ± 0.044, MIT CSAIL 0.004 ± 0.009); the rotational ones are not re-checked (the
# paper's text is not in this repository).
PUBLISHED = {
    "intel": (0.031, 0.026, 1.3, 4.7),
    "aces": (0.044, 0.044, 0.4, 0.4),
    "mit_csail": (0.004, 0.009, 0.05, 0.08),
}
DATA = {
    "intel": ("data/laser_2d/intel/intel.odom.txt", "data/laser_2d/intel/intel.scans.txt", "data/laser_2d/intel/intel.relations"),
    "aces": ("data/laser_2d/aces/aces.odom.txt", "data/laser_2d/aces/aces.scans.txt", "data/laser_2d/aces/aces.relations"),
    "mit_csail": (None, "data/laser_2d/mit-csail/mit-csail.clf", "data/laser_2d/mit-csail/mit-csail.relations"),
}


def tum_line(t, x, y, th):
    return f"{t:.6f} {x!r} {y!r} 0 0 0 {math.sin(th / 2)!r} {math.cos(th / 2)!r}\n"


def raw_odometry(log, out):
    odom, scans, _ = DATA[log]
    lines = []
    if odom is None:
        for line in open(os.path.join(ROOT, scans)):
            f = line.split()
            if not f or f[0] != "FLASER":
                continue
            n = int(f[1])
            x, y, th = map(float, f[2 + n + 3:2 + n + 6])
            lines.append(tum_line(float(f[2 + n + 6]), x, y, th))
    else:
        od = []
        for line in open(os.path.join(ROOT, odom)):
            if line.startswith("#") or not line.strip():
                continue
            f = line.split()
            od.append((float(f[0]), float(f[1]), float(f[2]), float(f[3])))
        i = 0
        for line in open(os.path.join(ROOT, scans)):
            if line.startswith("#") or not line.strip():
                continue
            t = float(line.split()[0])
            while i + 1 < len(od) and od[i + 1][0] <= t:
                i += 1
            if od[i][0] <= t:
                lines.append(tum_line(t, *od[i][1:]))
    with open(out, "w") as fh:
        fh.writelines(lines)


def evaluate(log, tum):
    rel = os.path.join(ROOT, DATA[log][2])
    r = subprocess.run(BIN + ["eval-relations", "--relations", rel, "--estimate", tum, "--json"],
                       check=True, capture_output=True, text=True, cwd=ROOT)
    return json.loads(r.stdout)


def run(pipeline):
    r = subprocess.run(BIN + ["run", pipeline, "--json"], capture_output=True, text=True, cwd=ROOT)
    sys.stderr.write(r.stderr[-2000:])
    r.check_returncode()
    return json.loads(r.stdout)


def main():
    logs = sys.argv[1:] or ["intel", "aces", "mit_csail"]
    if not os.environ.get("ESTIMATE_BIN"):
        subprocess.run(["cargo", "build", "--release", "-q", "--bin", "estimate"], check=True, cwd=ROOT)
    os.makedirs(os.path.join(ROOT, "out"), exist_ok=True)
    rows = []
    for log in logs:
        raw = os.path.join(ROOT, "out", f"{log}_raw_odometry.tum")
        raw_odometry(log, raw)
        rows.append((log, "raw odometry", evaluate(log, raw), None))
        slam = os.path.join("examples", "pipelines", f"{log}_laser_slam.toml")
        text = open(os.path.join(ROOT, slam)).read()
        lo_text = re.sub(r"enabled = true", "enabled = false", text)
        lo_text = lo_text.replace(f"{log}_laser_slam", f"{log}_laser_odometry_lo")
        lo_text = re.sub(r"\n\[\[outputs\]\]\ntype = \"(g2o|scan_map|occupancy_grid)\"\n(?:[^\[\n][^\n]*\n)*", "\n", lo_text)
        lo = os.path.join("examples", "pipelines", f".{log}_laser_odometry_lo.toml")
        with open(os.path.join(ROOT, lo), "w") as fh:
            fh.write(lo_text)
        try:
            m = run(lo)
        finally:
            os.remove(os.path.join(ROOT, lo))
        rows.append((log, "laser odometry (scan-to-map)", evaluate(log, os.path.join(ROOT, "out", f"{log}_laser_odometry_lo.tum")), m))
        m = run(slam)
        rows.append((log, "laser SLAM (loop closures)", evaluate(log, os.path.join(ROOT, "out", f"{log}_laser_slam.tum")), m))
    print("| log | trajectory | trans [m] | rot [deg] | relations used |")
    print("|---|---|---|---|---|")
    for log, name, e, _ in rows:
        print(f"| {log} | {name} | {e['trans_mean']:.3f} ± {e['trans_std']:.3f} | "
              f"{e['rot_mean_deg']:.2f} ± {e['rot_std_deg']:.2f} | {e['relations_used']} |")
    for log in logs:
        t, ts, r, rs = PUBLISHED[log]
        print(f"| {log} | Kümmerle et al. 2009, graph SLAM | {t:.3f} ± {ts:.3f} | {r:.2f} ± {rs:.2f} | |")


if __name__ == "__main__":
    main()
