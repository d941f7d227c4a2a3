"""Reference Riccati solution and LQR gains for vessel/tests/lqr.rs, from scipy.

The WAM-V tracking-error system of vessel::control (hull defaults of vessel::sim::hull, the
weights of `reference_weights()` in lqr.rs: Bryson's rule with 0.5 m, 5 deg, 0.3 m/s, 5 deg/s,
150 N, 300 N m; control period 0.05 s), discretised with scipy.linalg.expm (Van
Loan) and solved with scipy.linalg.solve_discrete_are, an independent implementation.

Run: pip install scipy==1.* numpy && python3 make_lqr_reference.py
Writes lqr_reference.json.
"""
import json

import numpy as np
from scipy.linalg import expm, solve_discrete_are

m = np.array([180.0 + 9.0, 180.0 + 18.0, 446.0 + 45.0])
d = np.array([51.3, 40.0, 400.0])
A = np.diag(-d / m)
B = np.diag(1.0 / m)
F = np.zeros((6, 6)); F[0:3, 3:6] = np.eye(3); F[3:6, 3:6] = A
G = np.zeros((6, 3)); G[3:6, :] = B
T = 0.05
big = np.zeros((9, 9)); big[0:6, 0:6] = F * T; big[0:6, 6:9] = G * T
E = expm(big)
Phi, Gam = E[0:6, 0:6], E[0:6, 6:9]
deg5 = np.deg2rad(5.0)
Q = np.diag([1 / 0.25, 1 / 0.25, 1 / deg5**2, 1 / 0.09, 1 / 0.09, 1 / deg5**2])
R = np.diag([1 / 150.0**2, 1 / 150.0**2, 1 / 300.0**2])
X = solve_discrete_are(Phi, Gam, Q, R)
K = np.linalg.solve(R + Gam.T @ X @ Gam, Gam.T @ X @ Phi)
with open("lqr_reference.json", "w") as f:
    json.dump({"dt_s": T, "phi": Phi.tolist(), "gamma": Gam.tolist(), "x": X.tolist(), "k": K.tolist()}, f, indent=1)
