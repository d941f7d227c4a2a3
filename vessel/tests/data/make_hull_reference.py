"""Reference convex hulls for vessel/tests/hulls.rs, from scipy.spatial.ConvexHull (Qhull).

An independent implementation of the hull the planner puts around each obstacle cluster
(vessel/src/guidance/clusters.rs, Andrew's monotone chain). The point sets are random: uniform
in a square, Gaussian blobs, points on a circle (every point a vertex), and integer lattice
points like cell corners (many collinear and repeated points, which a hull must leave out).
Qhull's 2-D vertices are the extreme points in counter-clockwise order; points on an edge are
not vertices.

Run: pip install scipy numpy && python3 make_hull_reference.py
Writes hull_reference.json: a list of {"kind", "points": [[x, y], ...], "hull": [[x, y], ...]}.
"""

import json

import numpy as np
from scipy.spatial import ConvexHull

rng = np.random.default_rng(2014)
cases = []


def add(kind, points):
    points = np.asarray(points, dtype=float)
    hull = ConvexHull(points)
    cases.append(
        {
            "kind": kind,
            "points": points.tolist(),
            "hull": points[hull.vertices].tolist(),
        }
    )


for n in [3, 4, 5, 8, 13, 30, 100, 400]:
    for _ in range(4):
        add("uniform", rng.uniform(-50.0, 50.0, size=(n, 2)))
        add("gaussian", rng.normal([10.0, -20.0], [3.0, 0.5], size=(n, 2)))
for n in [5, 17, 64]:
    a = np.sort(rng.uniform(0, 2 * np.pi, n))
    add("circle", np.c_[7.0 * np.cos(a), 7.0 * np.sin(a)] + [100.0, 200.0])
for n in [6, 20, 80, 300]:
    for _ in range(3):
        # Corners of random occupied cells of 0.25 m, as the planner builds hulls.
        cells = rng.integers(0, 12, size=(n, 2))
        corners = np.concatenate([cells + d for d in ([0, 0], [0, 1], [1, 0], [1, 1])])
        add("lattice", corners * 0.25)

with open("hull_reference.json", "w") as f:
    json.dump(cases, f)
print(len(cases), "cases")
