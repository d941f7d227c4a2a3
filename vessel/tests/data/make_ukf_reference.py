"""Reference run of the navigation filter for vessel/tests/ukf_reference.rs, with filterpy.

An independent implementation: filterpy's UnscentedKalmanFilter and MerweScaledSigmaPoints
(Van der Merwe's scaled sigma points, the same alpha, beta, kappa as the Rust filter), with the
paper's models written again here in numpy from the equations, not from the Rust code:

  state       x = (eta, nu, a, b), 18 states: eq. 22's state with the body acceleration a as a
              state driven by white jerk (the extension vessel/src/estimation/models.rs
              explains)
  process     eq. 22 extended: eta += T J(eta) nu + T^2/2 R a, v += T (a - w x v), w, a, b
              held; Q_k in the form of eq. 26 from jerk and angular acceleration, plus a
              gyro-bias random walk; long gaps split into steps of at most 0.05 s
  accel       eq. 27 with a from the state and the centripetal lever-arm term S(w)S(w) r; its
              noise R_acc + S(r) Q_wdot S(r)^T (the form of eq. 28-30)
  gyro        eq. 31 (stacked with the accelerometer into one 6-D update)
  magnet.     eq. 32
  GPS         eq. 40 through the closed form of eq. 33-39 (latitude, longitude in rad, height)

Two choices match the Rust filter rather than filterpy's defaults: the sigma points are drawn
again from (x, P) before every update (filterpy reuses those of the last predict, which is
wrong for a second update between predicts), and angle components use circular means and
wrapped residuals. Updates are gated as the Rust filter gates them (NIS against the chi-square
quantile at 0.999), and the rejections are counted.

Run: pip install filterpy numpy scipy && python3 make_ukf_reference.py
Reads nav_sequence.json (written by the ignored test `record_sequence`); writes
nav_filterpy.json with the state and covariance diagonal after every GPS fix.

`python3 make_ukf_reference.py --time SEQUENCE.json` instead times the same steps (predict +
IMU update per IMU sample, and the GPS update) and prints them as JSON: the baseline of the
`ukf_*` rows of `vessel bench`.
"""
import json
import os
import sys
import time as clock

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter, unscented_transform

HERE = os.path.dirname(os.path.abspath(__file__))
A_WGS, B_WGS = 6378137.0, 6356752.3142
E2 = (A_WGS**2 - B_WGS**2) / A_WGS**2
EP2 = (A_WGS**2 - B_WGS**2) / B_WGS**2
G = 9.80665
ANGLES = [3, 4, 5]

TIMING = len(sys.argv) == 3 and sys.argv[1] == "--time"
seq = json.load(open(sys.argv[2] if TIMING else os.path.join(HERE, "nav_sequence.json")))
est = seq["estimator"]
lever = np.array(seq["lever_arm_m"])
field = np.array(seq["field_ned_ut"])
datum = seq["datum"]


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def rot_nb(phi, th, psi):
    """R_b^n = Rz(psi) Ry(th) Rx(phi), eq. 5."""
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    return rz @ ry @ rx


def jac(x):
    """J(eta) of eq. 4."""
    phi, th = x[3], x[4]
    ct = np.cos(th)
    if abs(ct) < 1e-6:
        ct = np.copysign(1e-6, ct)
    t = np.array([
        [1, np.sin(phi) * np.sin(th) / ct, np.cos(phi) * np.sin(th) / ct],
        [0, np.cos(phi), -np.sin(phi)],
        [0, np.sin(phi) / ct, np.cos(phi) / ct],
    ])
    j = np.zeros((6, 6))
    j[:3, :3] = rot_nb(x[3], x[4], x[5])
    j[3:, 3:] = t
    return j


def skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def fx(x, dt):
    out = x.copy()
    j = jac(x)
    v, w, a = x[6:9], x[9:12], x[12:15]
    out[:6] = x[:6] + dt * j @ x[6:12]
    out[:3] += 0.5 * dt * dt * j[:3, :3] @ a
    out[6:9] = v + dt * (a - np.cross(w, v))
    return out


def q_k(x, dt):
    qw = np.diag(np.array(est["linear_jerk_std_mps3"] + est["angular_accel_std_radps2"]) ** 2)
    j = jac(x)
    gam = np.zeros((18, 6))
    gam[0:3, 0:3] = dt**3 / 6.0 * j[:3, :3]
    gam[3:6, 3:6] = 0.5 * dt * dt * j[3:, 3:]
    gam[6:9, 0:3] = 0.5 * dt * dt * np.eye(3)
    gam[9:12, 3:6] = dt * np.eye(3)
    gam[12:15, 0:3] = dt * np.eye(3)
    q = gam @ qw @ gam.T
    q = 0.5 * (q + q.T)
    q[15:, 15:] += np.eye(3) * est["gyro_bias_walk_radps_per_sqrt_s"] ** 2 * dt
    return q


def h_imu(x):
    w = x[9:12]
    s = skew(w)
    acc = x[12:15] + s @ s @ lever - rot_nb(x[3], x[4], x[5]).T @ np.array([0, 0, G])
    return np.concatenate([acc, w + x[15:18]])


def h_mag(x):
    return rot_nb(x[3], x[4], x[5]).T @ field


def geodetic_to_ecef(lat, lon, h):
    n = A_WGS**2 / np.sqrt(A_WGS**2 * np.cos(lat) ** 2 + B_WGS**2 * np.sin(lat) ** 2)
    return np.array([(n + h) * np.cos(lat) * np.cos(lon), (n + h) * np.cos(lat) * np.sin(lon),
                     (n * (1 - E2) + h) * np.sin(lat)])


def ecef_to_geodetic(r):
    """Eq. 33-39."""
    x, y, z = r
    p = np.hypot(x, y)
    th = np.arctan2(z * A_WGS, p * B_WGS)
    lat = np.arctan2(z + EP2 * B_WGS * np.sin(th) ** 3, p - E2 * A_WGS * np.cos(th) ** 3)
    lon = 2 * np.arctan(y / (x + p))
    n = A_WGS**2 / np.sqrt(A_WGS**2 * np.cos(lat) ** 2 + B_WGS**2 * np.sin(lat) ** 2)
    return np.array([lat, lon, p / np.cos(lat) - n])


lat0, lon0, h0 = datum["lat_rad"], datum["lon_rad"], datum["height_m"]
sl, cl, so, co = np.sin(lat0), np.cos(lat0), np.sin(lon0), np.cos(lon0)
R_EN = np.array([[-sl * co, -so, -cl * co], [-sl * so, co, -cl * so], [cl, 0, -sl]])
ORIGIN = geodetic_to_ecef(lat0, lon0, h0)


def h_gps(x):
    """Eq. 40."""
    return ecef_to_geodetic(R_EN @ x[:3] + ORIGIN)


def x_mean(sigmas, wm):
    m = np.dot(wm, sigmas)
    for i in ANGLES:
        m[i] = np.arctan2(np.dot(wm, np.sin(sigmas[:, i])), np.dot(wm, np.cos(sigmas[:, i])))
    return m


def x_residual(a, b):
    d = a - b
    d[ANGLES] = wrap(d[ANGLES])
    return d


def z_mean_gps(sigmas, wm):
    m = np.dot(wm, sigmas)
    m[1] = np.arctan2(np.dot(wm, np.sin(sigmas[:, 1])), np.dot(wm, np.cos(sigmas[:, 1])))
    return m


def z_residual_gps(a, b):
    d = a - b
    d[1] = wrap(d[1])
    return d


def state_add(x, dx):
    out = x + dx
    out[ANGLES] = wrap(out[ANGLES])
    return out


sig = seq["sigma"]
points = MerweScaledSigmaPoints(18, alpha=sig["alpha"], beta=sig["beta"], kappa=sig["kappa"],
                                subtract=x_residual)
ukf = UnscentedKalmanFilter(dim_x=18, dim_z=3, dt=0.01, fx=fx, hx=h_mag, points=points,
                            x_mean_fn=x_mean, residual_x=x_residual)
ukf.state_add = state_add
ukf.x = np.array(seq["start"]["x"], dtype=float)
ukf.P = np.array(seq["start"]["p"], dtype=float)
time = seq["start"]["time_s"]


def predict_to(t):
    global time
    while t > time + 1e-12:
        dt = min(t - time, 0.05)
        ukf.Q = q_k(ukf.x, dt)
        ukf.predict(dt=dt)
        time += dt


GATE = {6: 22.458, 3: 16.266}  # chi-square quantiles at 0.999, as the Rust filter gates
rejected = {"imu": 0, "mag": 0, "gps": 0}


def update(kind, z, h, r, z_mean=None, z_residual=None):
    z = np.asarray(z, dtype=float)
    ukf.sigmas_f = points.sigma_points(ukf.x, ukf.P)
    residual = z_residual if z_residual is not None else np.subtract
    # The innovation gate: the same unscented transform filterpy's update makes.
    sigmas_h = np.array([h(s) for s in ukf.sigmas_f])
    zp, s_cov = unscented_transform(sigmas_h, ukf.Wm, ukf.Wc, r, z_mean, residual)
    nu = residual(z, zp)
    if nu @ np.linalg.solve(s_cov, nu) > GATE[len(z)]:
        rejected[kind] += 1
        return
    ukf.z_mean = z_mean
    ukf.residual_z = residual
    ukf._dim_z = len(z)
    ukf.update(z, R=r, hx=h)
    ukf.P = 0.5 * (ukf.P + ukf.P.T)


q_wdot = np.diag(np.array(est["angular_accel_std_radps2"]) ** 2)
R_IMU = np.zeros((6, 6))
R_IMU[:3, :3] = skew(lever) @ q_wdot @ skew(lever).T + np.eye(3) * est["accel_std_mps2"] ** 2
R_IMU[3:, 3:] = np.eye(3) * est["gyro_std_radps"] ** 2
R_MAG = np.eye(3) * est["mag_std_ut"] ** 2
s2 = np.sin(lat0) ** 2
n_rad = A_WGS / np.sqrt(1 - E2 * s2)
m_rad = A_WGS * (1 - E2) / (1 - E2 * s2) ** 1.5
R_GPS = np.diag([(est["gps_horizontal_std_m"] / (m_rad + h0)) ** 2,
                 (est["gps_horizontal_std_m"] / ((n_rad + h0) * np.cos(lat0))) ** 2,
                 est["gps_vertical_std_m"] ** 2])

checkpoints = []
imu_us, gps_us = [], []
for r in seq["readings"]:
    start = clock.perf_counter_ns()
    predict_to(r["t"])
    if r["kind"] == "imu":
        update("imu", np.concatenate([r["acc"], r["gyro"]]), h_imu, R_IMU)
        imu_us.append((clock.perf_counter_ns() - start) / 1e3)
    elif r["kind"] == "mag":
        update("mag", r["field"], h_mag, R_MAG)
    else:
        start = clock.perf_counter_ns()
        update("gps", [r["lat"], r["lon"], r["h"]], h_gps, R_GPS, z_mean_gps, z_residual_gps)
        gps_us.append((clock.perf_counter_ns() - start) / 1e3)
        checkpoints.append({"t": r["t"], "x": ukf.x.tolist(), "p_diag": np.diag(ukf.P).tolist()})

if TIMING:
    print(json.dumps({"imu_median_us": float(np.median(imu_us)), "imu_p99_us": float(np.percentile(imu_us, 99)),
                      "gps_median_us": float(np.median(gps_us)), "gps_p99_us": float(np.percentile(gps_us, 99)),
                      "imu_samples": len(imu_us), "gps_samples": len(gps_us)}))
    sys.exit(0)

json.dump({"filterpy": "UnscentedKalmanFilter + MerweScaledSigmaPoints", "rejected": rejected,
           "checkpoints": checkpoints},
          open(os.path.join(HERE, "nav_filterpy.json"), "w"))
print(f"{len(checkpoints)} checkpoints written to nav_filterpy.json; rejected {rejected}")
