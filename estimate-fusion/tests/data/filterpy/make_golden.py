"""Golden values for the EKF test `ekf_nonlinear::filterpy_range_bearing`.

Runs FilterPy's `ExtendedKalmanFilter` (filterpy 2.0.0) on a unicycle with range-bearing
measurements to known landmarks, and writes the inputs (controls, measurements) and the
filtered means and covariances after every predict and update to `range_bearing.json`.

Parameterisation: the state is the plain vector (x, y, theta). The Rust side models it as an
`Rn<3>` state (vector addition as the group), where the error-state EKF and FilterPy's additive
EKF are the same filter: the error state is the additive one and the covariance reset is the
identity. (For an SE(2) state with right perturbations the covariance lives in the body frame:
P_body = T^-1 P_additive T^-T with T = blockdiag(R(theta), 1) to first order, and the two filters
differ at second order in the prediction, so they could only be compared after converting.)

Motion (Bakirci et al. eqs. 11-13 with the midpoint heading dropped for a plain Euler step):
x' = x + v dt cos(theta), y' = y + v dt sin(theta), theta' = theta + w dt, process noise Q.
Measurement of landmark L: range = |L - p|, bearing = atan2(Ly - y, Lx - x) - theta, noise R;
the bearing residual is wrapped to (-pi, pi].

Run:  python3 make_golden.py   (writes range_bearing.json next to this script)
"""

import json
import math
import os

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

DT = 0.1
STEPS = 60
Q = np.diag([0.02**2, 0.02**2, 0.01**2])
R = np.diag([0.1**2, 0.02**2])
LANDMARKS = [(5.0, 5.0), (-3.0, 4.0), (2.0, -4.0)]
X0 = np.array([0.0, 0.0, 0.3])
P0 = np.diag([0.3**2, 0.3**2, 0.1**2])


def wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def motion(x, u):
    v, w = u
    return np.array([x[0] + v * DT * math.cos(x[2]), x[1] + v * DT * math.sin(x[2]), x[2] + w * DT])


def motion_jacobian(x, u):
    v, _ = u
    return np.array([[1.0, 0.0, -v * DT * math.sin(x[2])], [0.0, 1.0, v * DT * math.cos(x[2])], [0.0, 0.0, 1.0]])


def h(x, lm):
    dx, dy = lm[0] - x[0], lm[1] - x[1]
    return np.array([math.hypot(dx, dy), math.atan2(dy, dx) - x[2]])


def h_jacobian(x, lm):
    dx, dy = lm[0] - x[0], lm[1] - x[1]
    q = dx * dx + dy * dy
    r = math.sqrt(q)
    return np.array([[-dx / r, -dy / r, 0.0], [dy / q, -dx / q, -1.0]])


def residual(a, b):
    y = a - b
    y[1] = wrap(y[1])
    return y


class Unicycle(ExtendedKalmanFilter):
    def predict_x(self, u=0):
        self.x = motion(self.x, u)


def main():
    rng = np.random.default_rng(20261214)
    truth = X0 + rng.multivariate_normal(np.zeros(3), P0)
    ekf = Unicycle(dim_x=3, dim_z=2)
    ekf.x = X0.copy()
    ekf.P = P0.copy()
    ekf.Q = Q.copy()
    ekf.R = R.copy()
    steps = []
    for k in range(STEPS):
        u = (1.0 + 0.5 * math.sin(0.1 * k), 0.3 * math.cos(0.05 * k))
        truth = motion(truth, u) + rng.multivariate_normal(np.zeros(3), Q)
        ekf.F = motion_jacobian(ekf.x, u)
        ekf.predict(u=u)
        predicted = (ekf.x.copy(), ekf.P.copy())
        lm_index = k % len(LANDMARKS)
        lm = LANDMARKS[lm_index]
        z = h(truth, lm) + rng.multivariate_normal(np.zeros(2), R)
        z[1] = wrap(z[1])
        ekf.update(z, HJacobian=h_jacobian, Hx=h, args=(lm,), hx_args=(lm,), residual=residual)
        steps.append({
            "u": list(u),
            "landmark": lm_index,
            "z": z.tolist(),
            "predicted_x": predicted[0].tolist(),
            "predicted_p": predicted[1].tolist(),
            "x": ekf.x.tolist(),
            "p": ekf.P.tolist(),
        })
    out = {
        "generator": "make_golden.py, filterpy 2.0.0 ExtendedKalmanFilter (Joseph-form update)",
        "dt": DT,
        "q": Q.tolist(),
        "r": R.tolist(),
        "landmarks": [list(l) for l in LANDMARKS],
        "x0": X0.tolist(),
        "p0": P0.tolist(),
        "steps": steps,
    }
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "range_bearing.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
