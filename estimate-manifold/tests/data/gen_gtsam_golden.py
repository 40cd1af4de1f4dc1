#!/usr/bin/env python3
"""Generate `gtsam_golden.json`: reference values from GTSAM for Rot2, Pose2, Rot3 and Pose3.

Run from this directory (the output is deterministic for a given GTSAM/numpy/mpmath version):

    pip install gtsam==4.3.0 mpmath
    python3 gen_gtsam_golden.py            # writes gtsam_golden.json next to this script

Everything written under a group's `gtsam` fields is GTSAM's own raw output, in GTSAM's
conventions (tangent orders are stated in the file's `groups.<G>.tangent_order`). No convention
is converted here: the Rust test (`tests/gtsam_golden.rs`) does the Pose3 (omega, v) -> (v, omega)
permutation explicitly.

Every Exp, Log and Jacobian is also recomputed at 50 significant digits with mpmath (matrix
exponential/logarithm of the hat matrix, and the series J_r = sum (-ad)^k / (k+1)!). GTSAM's value
is checked against that independent reference; where the two differ by more than
`FLAG_TOL * max(1, |value|)` the mpmath value is stored beside GTSAM's under `reference`, with
GTSAM's error under `gtsam_error`, and the Rust test compares against the reference for that
field. This happens where GTSAM's closed forms lose digits (e.g. Pose2::Logmap at theta = 1e-9,
whose translation part is off by ~1e-7). The script also asserts that GTSAM's Expmap is the true
group exponential (no other chart) and that ExpmapDerivative is the right Jacobian.

Matrices are flattened row-major. Floats are written with Python's shortest round-trip repr.
"""

import importlib.metadata
import json
import math
import os
import sys

import gtsam
import mpmath as mp
import numpy as np

SEED = 20261214
FLAG_TOL = 1e-11
mp.mp.dps = 50
PI = math.pi

# Rotation angles that stress the closed forms: the small-angle Taylor branches and the cut at pi.
SPECIAL_ANGLES = [0.0, 1e-12, 1e-9, 1e-6, PI - 1e-6, PI - 1e-9]

rng = np.random.default_rng(SEED)


# ---------------------------------------------------------------------------------------------
# Small helpers
# ---------------------------------------------------------------------------------------------


def flat(m):
    """Row-major list of floats."""
    return [float(v) for v in np.asarray(m, dtype=float).reshape(-1)]


def fl(v):
    return [float(x) for x in np.asarray(v, dtype=float).reshape(-1)]


def unit(v):
    return v / np.linalg.norm(v)


def rand_axis():
    return unit(rng.normal(size=3))


def mpm(a):
    return mp.matrix(np.asarray(a, dtype=float).tolist())


def to_np(m):
    return np.array([[float(m[i, j]) for j in range(m.cols)] for i in range(m.rows)])


def mp_expm(a):
    return mp.expm(mpm(a))


def mp_jr(ad):
    """J_r(xi) = sum_k (-ad_xi)^k / (k+1)!, an entire series, at 50 digits."""
    n = ad.rows
    term = mp.eye(n)
    total = mp.eye(n)
    neg = -ad
    k = 0
    while True:
        k += 1
        term = term * neg / (k + 1)
        total += term
        if mp.mnorm(term, 1) < mp.mpf(10) ** (-45):
            break
        if k > 2000:
            raise RuntimeError("J_r series did not converge")
    return total


def max_err(got, ref):
    got = np.asarray(got, dtype=float).reshape(-1)
    ref = np.asarray(ref, dtype=float).reshape(-1)
    return float(np.max(np.abs(got - ref) / np.maximum(1.0, np.abs(ref))))


stats = {}


def check(entry, field, gtsam_value, ref_value, group):
    """Record GTSAM's value; attach the mpmath reference where GTSAM is off."""
    entry[field] = fl(gtsam_value)
    if ref_value is None:
        return
    err = max_err(gtsam_value, ref_value)
    key = f"{group}.{field}"
    stats.setdefault(key, [0, 0.0, 0])
    stats[key][0] += 1
    stats[key][1] = max(stats[key][1], err)
    if err > FLAG_TOL:
        stats[key][2] += 1
        entry.setdefault("reference", {})[field] = fl(ref_value)
        entry.setdefault("gtsam_error", {})[field] = err


# ---------------------------------------------------------------------------------------------
# Hat/vee in GTSAM's tangent orders
# ---------------------------------------------------------------------------------------------


def skew3(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def hat(group, xi):
    xi = np.asarray(xi, dtype=float)
    if group == "Rot2":
        return np.array([[0.0, -xi[0]], [xi[0], 0.0]])
    if group == "Pose2":  # (x, y, theta)
        return np.array([[0.0, -xi[2], xi[0]], [xi[2], 0.0, xi[1]], [0.0, 0.0, 0.0]])
    if group == "Rot3":
        return skew3(xi)
    if group == "Pose3":  # (omega, v)
        m = np.zeros((4, 4))
        m[:3, :3] = skew3(xi[:3])
        m[:3, 3] = xi[3:]
        return m
    raise ValueError(group)


def vee_mp(group, m):
    if group == "Rot2":
        return [(m[1, 0] - m[0, 1]) / 2]
    if group == "Pose2":
        return [m[0, 2], m[1, 2], (m[1, 0] - m[0, 1]) / 2]
    if group == "Rot3":
        return [(m[2, 1] - m[1, 2]) / 2, (m[0, 2] - m[2, 0]) / 2, (m[1, 0] - m[0, 1]) / 2]
    if group == "Pose3":
        return [
            (m[2, 1] - m[1, 2]) / 2,
            (m[0, 2] - m[2, 0]) / 2,
            (m[1, 0] - m[0, 1]) / 2,
            m[0, 3],
            m[1, 3],
            m[2, 3],
        ]
    raise ValueError(group)


DIMS = {"Rot2": 1, "Pose2": 3, "Rot3": 3, "Pose3": 6}


def ad_mp(group, xi):
    """The little adjoint ad_xi (D x D) from the Lie bracket of hat matrices, in mpmath."""
    d = DIMS[group]
    h = mpm(hat(group, xi))
    out = mp.zeros(d, d)
    for i in range(d):
        e = np.zeros(d)
        e[i] = 1.0
        he = mpm(hat(group, e))
        col = vee_mp(group, h * he - he * h)
        for r in range(d):
            out[r, i] = col[r]
    return out


def big_adjoint(group, xmat):
    """Ad(X) from X hat(e_i) X^-1, in floats (a sanity check of GTSAM's AdjointMap)."""
    d = DIMS[group]
    xinv = np.linalg.inv(xmat)
    out = np.zeros((d, d))
    for i in range(d):
        e = np.zeros(d)
        e[i] = 1.0
        m = xmat @ hat(group, e) @ xinv
        out[:, i] = [float(v) for v in vee_mp(group, mpm(m))]
    return out


def mp_so3_log(r):
    """Log of a 3x3 rotation at 50 digits: Shepperd's quaternion, then 2 atan2(|v|, w)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    cands = [tr, r[0, 0], r[1, 1], r[2, 2]]
    k = max(range(4), key=lambda i: cands[i])
    if k == 0:
        w = mp.sqrt(1 + tr) / 2
        x, y, z = (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)
    else:
        i = k - 1
        j, l = (i + 1) % 3, (i + 2) % 3
        q = [0, 0, 0]
        q[i] = mp.sqrt(1 + r[i, i] - r[j, j] - r[l, l]) / 2
        w = (r[l, j] - r[j, l]) / (4 * q[i])
        q[j] = (r[j, i] + r[i, j]) / (4 * q[i])
        q[l] = (r[l, i] + r[i, l]) / (4 * q[i])
        x, y, z = q
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    n = mp.sqrt(x * x + y * y + z * z)
    if n == 0:
        return [mp.mpf(0)] * 3
    theta = 2 * mp.atan2(n, w)
    return [theta * x / n, theta * y / n, theta * z / n]


def mp_log(group, xmat):
    """Log at 50 digits from closed forms: angle/axis of the rotation, then rho = V(phi)^-1 t."""
    m = mpm(xmat)
    if group in ("Rot2", "Pose2"):
        th = mp.atan2(m[1, 0] - m[0, 1], m[0, 0] + m[1, 1])
        if group == "Rot2":
            out = [th]
        else:
            v = mp_jr(-mp.matrix([[0, -th], [th, 0]]))  # V(theta) = sum (theta^)^k / (k+1)!
            rho = mp.lu_solve(v, mp.matrix([m[0, 2], m[1, 2]]))
            out = [rho[0], rho[1], th]
    else:
        phi = mp_so3_log(m)
        if group == "Rot3":
            out = phi
        else:
            phihat = mp.matrix([[0, -phi[2], phi[1]], [phi[2], 0, -phi[0]], [-phi[1], phi[0], 0]])
            v = mp_jr(-phihat)  # V(phi) = J_l(phi) = J_r(-phi)
            rho = mp.lu_solve(v, mp.matrix([m[0, 3], m[1, 3], m[2, 3]]))
            out = phi + [rho[0], rho[1], rho[2]]
    out = np.array([float(v) for v in out])
    # The reference must reproduce X.
    back = to_np(mp_expm(hat(group, out)))
    assert np.max(np.abs(back - np.asarray(xmat))) < 1e-12 * max(1.0, np.abs(xmat).max()), (group, xmat)
    return out


def rot_angle(group, xi):
    xi = np.asarray(xi, dtype=float)
    if group == "Rot2":
        return abs(xi[0])
    if group == "Pose2":
        return abs(xi[2])
    if group == "Rot3":
        return float(np.linalg.norm(xi))
    return float(np.linalg.norm(xi[:3]))


# ---------------------------------------------------------------------------------------------
# Inputs
# ---------------------------------------------------------------------------------------------


def signed_specials():
    out = []
    for a in SPECIAL_ANGLES:
        out.append(a)
        if a != 0.0:
            out.append(-a)
    return out


def rand_translation(dim):
    scale = rng.choice([1.0, 1.0, 1.0, 10.0, 100.0])
    return rng.uniform(-5.0, 5.0, size=dim) * scale


def tangent_inputs(group, n_random):
    """(tag, xi) pairs: the special angles, then random ones (a few past pi, for Exp only)."""
    out = []
    if group == "Rot2":
        for a in signed_specials():
            out.append((f"theta={a!r}", np.array([a])))
        for _ in range(n_random):
            out.append(("random", np.array([rng.uniform(-PI, PI)])))
        for _ in range(4):
            out.append(("beyond_pi", np.array([rng.uniform(PI, 3 * PI) * rng.choice([-1, 1])])))
    elif group == "Pose2":
        for a in signed_specials():
            for _ in range(2):
                v = rand_translation(2)
                out.append((f"theta={a!r}", np.array([v[0], v[1], a])))
        out.append(("pure_translation", np.array([1.5, -2.5, 0.0])))
        for _ in range(n_random):
            v = rand_translation(2)
            out.append(("random", np.array([v[0], v[1], rng.uniform(-PI, PI)])))
        for _ in range(4):
            v = rand_translation(2)
            a = rng.uniform(PI, 2 * PI - 0.5) * rng.choice([-1, 1])
            out.append(("beyond_pi", np.array([v[0], v[1], a])))
    elif group == "Rot3":
        for a in SPECIAL_ANGLES:
            for _ in range(3):
                out.append((f"angle={a!r}", rand_axis() * a))
        for _ in range(n_random):
            out.append(("random", rand_axis() * rng.uniform(0.0, PI)))
        for _ in range(4):
            out.append(("beyond_pi", rand_axis() * rng.uniform(PI, 2 * PI - 0.5)))
    elif group == "Pose3":
        for a in SPECIAL_ANGLES:
            for _ in range(3):
                out.append((f"angle={a!r}", np.concatenate([rand_axis() * a, rand_translation(3)])))
        out.append(("pure_translation", np.array([0.0, 0.0, 0.0, 1.5, -2.5, 0.5])))
        for _ in range(n_random):
            w = rand_axis() * rng.uniform(0.0, PI)
            out.append(("random", np.concatenate([w, rand_translation(3)])))
        for _ in range(4):
            w = rand_axis() * rng.uniform(PI, 2 * PI - 0.5)
            out.append(("beyond_pi", np.concatenate([w, rand_translation(3)])))
    return out


def random_rot3():
    q = unit(rng.normal(size=4))
    return gtsam.Rot3(q[0], q[1], q[2], q[3])


def element_inputs(group, n_random):
    """(tag, gtsam element, at_pi) triples for Log and AdjointMap."""
    out = []
    if group == "Rot2":
        for a in signed_specials() + [PI, -PI]:
            out.append((f"theta={a!r}", gtsam.Rot2(a), abs(a) == PI))
        for _ in range(n_random):
            out.append(("random", gtsam.Rot2(rng.uniform(-PI, PI)), False))
    elif group == "Pose2":
        for a in signed_specials() + [PI]:
            for _ in range(2):
                v = rand_translation(2)
                out.append((f"theta={a!r}", gtsam.Pose2(v[0], v[1], a), a == PI))
        for _ in range(n_random):
            v = rand_translation(2)
            out.append(("random", gtsam.Pose2(v[0], v[1], rng.uniform(-PI, PI)), False))
    elif group == "Rot3":
        for a in SPECIAL_ANGLES + [PI]:
            for _ in range(3):
                out.append((f"angle={a!r}", gtsam.Rot3.Expmap(rand_axis() * a), a == PI))
        for _ in range(n_random):
            out.append(("random", random_rot3(), False))
    elif group == "Pose3":
        for a in SPECIAL_ANGLES + [PI]:
            for _ in range(3):
                r = gtsam.Rot3.Expmap(rand_axis() * a)
                out.append((f"angle={a!r}", gtsam.Pose3(r, rand_translation(3)), a == PI))
        for _ in range(n_random):
            out.append(("random", gtsam.Pose3(random_rot3(), rand_translation(3)), False))
    return out


def pair_inputs(group, n_random):
    tangents = [xi for _, xi in tangent_inputs(group, n_random)]
    elems = [e for _, e, _ in element_inputs(group, n_random)]
    cls = getattr(gtsam, group)
    out = []
    # Pair specials with random elements, then random with random.
    for xi in tangents[: len(tangents) // 3]:
        out.append((cls.Expmap(xi), elems[rng.integers(len(elems))]))
    while len(out) < n_random + len(tangents) // 3:
        out.append((elems[rng.integers(len(elems))], elems[rng.integers(len(elems))]))
    return out


# ---------------------------------------------------------------------------------------------
# Element encodings
# ---------------------------------------------------------------------------------------------


def encode(group, x):
    """An element as GTSAM stores it: its matrix (row-major), plus its parameters in 2-D."""
    if group == "Rot2":
        return {"theta": float(x.theta()), "matrix": flat(x.matrix())}
    if group == "Pose2":
        return {"xyt": [float(x.x()), float(x.y()), float(x.theta())], "matrix": flat(x.matrix())}
    return {"matrix": flat(x.matrix())}


# ---------------------------------------------------------------------------------------------
# Generation
# ---------------------------------------------------------------------------------------------

N_TANGENT = {"Rot2": 120, "Pose2": 120, "Rot3": 120, "Pose3": 110}
N_ELEM = {"Rot2": 120, "Pose2": 120, "Rot3": 120, "Pose3": 110}
N_PAIR = {"Rot2": 80, "Pose2": 80, "Rot3": 70, "Pose3": 60}


def gen_group(group):
    cls = getattr(gtsam, group)
    has_jac = hasattr(cls, "ExpmapDerivative") and group != "Rot2"
    tangent = []
    for tag, xi in tangent_inputs(group, N_TANGENT[group]):
        e = {"tag": tag, "xi": fl(xi)}
        x = cls.Expmap(xi)
        check(e, "Expmap", x.matrix(), to_np(mp_expm(hat(group, xi))), group)
        if has_jac:
            jr = mp_jr(ad_mp(group, xi))
            check(e, "ExpmapDerivative", cls.ExpmapDerivative(xi), to_np(jr), group)
            if rot_angle(group, xi) < PI:
                check(e, "LogmapDerivative", cls.LogmapDerivative(xi), to_np(mp.inverse(jr)), group)
        tangent.append(e)

    elements = []
    for tag, x, at_pi in element_inputs(group, N_ELEM[group]):
        e = {"tag": tag, "X": encode(group, x), "at_pi": at_pi}
        m = x.matrix()
        # At exactly pi the principal logarithm is not unique; no mpmath reference there.
        check(e, "Logmap", cls.Logmap(x), None if at_pi else mp_log(group, m), group)
        check(e, "AdjointMap", x.AdjointMap(), big_adjoint(group, m), group)
        elements.append(e)

    pairs = []
    for a, b in pair_inputs(group, N_PAIR[group]):
        ma, mb = a.matrix(), b.matrix()
        e = {"A": encode(group, a), "B": encode(group, b)}
        check(e, "compose", a.compose(b).matrix(), ma @ mb, group)
        check(e, "between", a.between(b).matrix(), np.linalg.inv(ma) @ mb, group)
        pairs.append(e)

    return {"tangent": tangent, "elements": elements, "pairs": pairs}


TANGENT_ORDER = {
    "Rot2": ["theta"],
    "Pose2": ["x", "y", "theta"],
    "Rot3": ["omega_x", "omega_y", "omega_z"],
    "Pose3": ["omega_x", "omega_y", "omega_z", "v_x", "v_y", "v_z"],
}


def main():
    out_path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "gtsam_golden.json")
    groups = {}
    for g in ["Rot2", "Pose2", "Rot3", "Pose3"]:
        groups[g] = gen_group(g)
        groups[g]["tangent_order"] = TANGENT_ORDER[g]
    data = {
        "meta": {
            "generator": "estimate-manifold/tests/data/gen_gtsam_golden.py",
            "gtsam_version": importlib.metadata.version("gtsam"),
            "numpy_version": np.__version__,
            "mpmath_version": mp.__version__,
            "python_version": sys.version.split()[0],
            "seed": SEED,
            "flag_tol": FLAG_TOL,
            "layout": (
                "Matrices are row-major flat arrays. Rot2 elements: {theta, matrix 2x2}; Pose2: "
                "{xyt=[x,y,theta], matrix 3x3 homogeneous}; Rot3: {matrix 3x3}; Pose3: {matrix 4x4 "
                "homogeneous}. tangent[]: xi (GTSAM order), Expmap (matrix), ExpmapDerivative (right "
                "Jacobian J_r(xi)), LogmapDerivative (J_r^-1(xi), only for rotation angle < pi). "
                "elements[]: X, Logmap(X), AdjointMap(X), at_pi (rotation angle exactly pi: Log "
                "is ambiguous, xi and its pi-flipped twin are both valid). pairs[]: A, B, "
                "compose = A*B, between = A^-1*B (matrices). Optional reference{field} holds the "
                "50-digit mpmath value where GTSAM's own value is off by more than flag_tol "
                "(relative to max(1,|v|)); gtsam_error{field} gives GTSAM's error."
            ),
        },
        "groups": groups,
    }
    with open(out_path, "w") as f:
        json.dump(data, f, separators=(",", ":"))
        f.write("\n")
    print(f"wrote {out_path}: {os.path.getsize(out_path)} bytes")
    print("GTSAM vs mpmath (field: checked, max rel err, flagged):")
    for k, (n, err, flagged) in sorted(stats.items()):
        print(f"  {k:28s} {n:4d}  {err:.2e}  {flagged}")


if __name__ == "__main__":
    main()
