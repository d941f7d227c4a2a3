"""Reference solutions of the allocation problem, paper eq. 13, for vessel/tests/allocation.rs.

An independent solver (scipy's SLSQP on the full nonlinear problem, not our SQP) minimises
    f'Pf + s'Ms + (a - a0)'W(a - a0)
subject to B(a) f + s = tau,  f_min <= f <= f_max,  |a| <= a_max,  |a - a0| <= da_max,
with the WAM-V geometry and the weights of vessel::allocation::AllocationConfig::default().

Run: pip install scipy==1.* numpy && python3 make_allocation_reference.py
Writes allocation_reference.csv.
"""
import csv

import numpy as np
from scipy.optimize import minimize

LX = np.array([-2.374, -2.374])
LY = np.array([-1.027, 1.027])
F_MIN, F_MAX = -100.0, 250.0
A_MAX = np.pi / 4
DA_MAX = 0.6 * 0.05
P, W, M = 1.0, 200.0, 1.0e6


def b_of(a):
    return np.vstack([np.cos(a), np.sin(a), -LY * np.cos(a) + LX * np.sin(a)])


def solve(tau, f0, a0):
    # SLSQP is scale-sensitive: it works on the cost divided by M (same minimiser).
    def cost(x):
        f, a, s = x[0:2], x[2:4], x[4:7]
        return (P * f @ f + M * s @ s + W * (a - a0) @ (a - a0)) / M

    def eq(x):
        f, a, s = x[0:2], x[2:4], x[4:7]
        return b_of(a) @ f + s - tau

    bounds = [(F_MIN, F_MAX)] * 2 + [
        (max(-A_MAX, a0[i] - DA_MAX), min(A_MAX, a0[i] + DA_MAX)) for i in range(2)
    ] + [(None, None)] * 3
    ls = np.clip(np.linalg.lstsq(b_of(a0), tau, rcond=None)[0], F_MIN, F_MAX)
    starts = [np.concatenate([f, a0, tau - b_of(a0) @ f]) for f in (f0, ls, np.zeros(2))]
    best = None
    # Several starts guard against SLSQP stopping at a poor local point.
    for start in starts:
        r = minimize(cost, start, method="SLSQP", bounds=bounds, constraints=[{"type": "eq", "fun": eq}],
                     options={"ftol": 1e-14, "maxiter": 1000})
        if r.success and (best is None or r.fun < best.fun):
            best = r
    return best


rng = np.random.default_rng(2014)
rows = []
while len(rows) < 60:
    a0 = rng.uniform(-0.7, 0.7, 2)
    f0 = rng.uniform(-80, 230, 2)
    if len(rows) % 3 == 0:
        # Attainable from a0 within one step: no slack needed.
        a = a0 + rng.uniform(-DA_MAX, DA_MAX, 2)
        tau = b_of(a) @ rng.uniform(-90, 240, 2)
    else:
        tau = rng.uniform([-300, -150, -400], [500, 150, 400])
    r = solve(tau, f0, a0)
    if r is None:
        continue
    rows.append(list(tau) + list(f0) + list(a0) + list(r.x) + [r.fun * M])

with open("allocation_reference.csv", "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(["tau_x", "tau_y", "tau_n", "f0_l", "f0_r", "a0_l", "a0_r",
                "f_l", "f_r", "a_l", "a_r", "s_x", "s_y", "s_n", "cost"])
    for row in rows:
        w.writerow([repr(float(v)) for v in row])
