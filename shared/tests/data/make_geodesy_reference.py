"""Reference data for shared/tests/reference.rs, from pymap3d (an independent implementation).

Run: pip install pymap3d==3.* && python3 make_geodesy_reference.py
Writes geodesy_reference.csv: a geodetic point, its ECEF position, and its NED position about a
fixed origin near the 2014 RobotX venue (Sand Island, Honolulu), all on the WGS-84 ellipsoid.
"""
import csv
import random

import pymap3d

ORIGIN = (21.3099, -157.8899, 0.0)  # deg, deg, m
random.seed(2014)
points = [
    (0.0, 0.0, 0.0),
    (45.0, 45.0, 1000.0),
    (-33.8688, 151.2093, 58.0),   # Sydney
    (-32.9283, 151.7817, 10.0),   # Newcastle, NSW
    (21.3099, -157.8899, 0.0),    # the origin itself
    (21.3110, -157.8880, 2.5),    # ~200 m away
    (89.5, 10.0, 0.0),
    (-89.5, -170.0, 3000.0),
    (1.0, 179.9, -50.0),
]
for _ in range(40):
    points.append((random.uniform(-85, 85), random.uniform(-180, 180), random.uniform(-500, 9000)))
for _ in range(20):  # near the venue, where the NED frame is used
    points.append((ORIGIN[0] + random.uniform(-0.02, 0.02), ORIGIN[1] + random.uniform(-0.02, 0.02),
                   random.uniform(-5, 30)))

ell = pymap3d.Ellipsoid.from_name("wgs84")
with open("geodesy_reference.csv", "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["lat_deg", "lon_deg", "h_m", "x_m", "y_m", "z_m", "north_m", "east_m", "down_m"])
    for lat, lon, h in points:
        x, y, z = pymap3d.geodetic2ecef(lat, lon, h, ell=ell)
        n, e, d = pymap3d.geodetic2ned(lat, lon, h, *ORIGIN, ell=ell)
        w.writerow([repr(v) for v in (lat, lon, h, x, y, z, n, e, d)])
