#!/usr/bin/env python3
"""Writes the self-made test skeletons tests/data/*.json (rerun: `python3 tests/data/make.py`).

Each file is a JSON skeleton {"vertices", "radii", "edges"} with realistic spacing: edges about
as long as the radius (radius 1 unless said). Output is deterministic.

  straight_tube  a 20-long straight tube along x
  arc            a half circle of radius 10
  y              three 10-long branches at 120 degrees in the xy plane
  t              a 20-long bar along x with a 10-long perpendicular branch (+y) at its middle
  plus           four 10-long branches at 90 degrees in the xy plane
  jack           six 10-long branches along +-x, +-y, +-z
  star7, star12  one vertex with 7 / 12 branches of length 8 along Fibonacci-sphere directions
  ring_arms      a circle of radius 10 with 4 outward 8-long arms (1 cycle)
  grid3x3        a 3x3 grid 10 apart in the xy plane, grid edges subdivided to ~1.43 (4 cycles)
  tight          four 8-long branches: two 25 degrees apart (their tubes overlap for 4.5
                 radii), one 35 degrees from them out of plane, one opposite
  tree           a bifurcating 3-D tree of depth 4 (31 branches, 16 leaves): length and radius
                 shrink 0.7x per level, children at 40 degrees from their parent
  taper          a 20-long straight tube along x whose radius falls 5x, 1 -> 0.2, vertices
                 1 apart (the spacing is the resampler's to fix)
  broom          a degree-4 point with three branches forward, two of them 33 degrees apart
                 (58 and 86 from the third), and a trunk back; every arm two 12.5-long edges
                 (the thin trees' junctions, whose tubes overlap for 3.5 radii)
"""

import json
import math
import os

HERE = os.path.dirname(os.path.abspath(__file__))


class Builder:
    def __init__(self):
        self.vertices = []
        self.radii = []
        self.edges = []

    def vertex(self, p, r=1.0):
        self.vertices.append([float(c) for c in p])
        self.radii.append(float(r))
        return len(self.vertices) - 1

    def edge(self, a, b):
        self.edges.append([a, b])

    def polyline_from(self, start, points, r=1.0):
        """Vertices at `points`, chained to the existing vertex `start`; returns the last index."""
        prev = start
        for p in points:
            v = self.vertex(p, r)
            self.edge(prev, v)
            prev = v
        return prev

    def branch(self, start, direction, length, segments, r=1.0):
        o = self.vertices[start]
        d = normalize(direction)
        pts = [add(o, scale(d, length * k / segments)) for k in range(1, segments + 1)]
        return self.polyline_from(start, pts, r)

    def write(self, name):
        def num(x):
            x = round(x, 9)
            if x == 0:
                x = 0.0  # no "-0.0"
            return repr(int(x)) if x == int(x) else repr(x)

        lines = ['{"vertices": [']
        lines.append(",\n".join(" [" + ", ".join(num(c) for c in p) + "]" for p in self.vertices))
        lines.append('], "radii": [' + ", ".join(num(r) for r in self.radii) + "],")
        lines.append(' "edges": [' + ", ".join("[%d, %d]" % tuple(e) for e in self.edges) + "]}")
        text = "\n".join(lines) + "\n"
        json.loads(text)  # sanity
        with open(os.path.join(HERE, name + ".json"), "w") as f:
            f.write(text)


def add(a, b):
    return [x + y for x, y in zip(a, b)]


def scale(a, s):
    return [x * s for x in a]


def normalize(a):
    n = math.sqrt(sum(x * x for x in a))
    return [x / n for x in a]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def rotate(v, axis, angle):
    """Rodrigues rotation of v about the unit axis."""
    k = normalize(axis)
    c, s = math.cos(angle), math.sin(angle)
    kv = cross(k, v)
    kd = sum(x * y for x, y in zip(k, v))
    return [v[i] * c + kv[i] * s + k[i] * kd * (1 - c) for i in range(3)]


def star(directions, length, segments):
    b = Builder()
    c = b.vertex([0, 0, 0])
    for d in directions:
        b.branch(c, d, length, segments)
    return b


def fibonacci_sphere(n):
    golden = math.pi * (3 - math.sqrt(5))
    out = []
    for i in range(n):
        z = 1 - 2 * (i + 0.5) / n
        r = math.sqrt(1 - z * z)
        out.append([r * math.cos(golden * i), r * math.sin(golden * i), z])
    return out


def circle_point(radius, angle):
    return [radius * math.cos(angle), radius * math.sin(angle), 0.0]


def main():
    # straight_tube: 20 long, 20 edges of length 1.
    b = Builder()
    b.branch(b.vertex([0, 0, 0]), [1, 0, 0], 20, 20)
    b.write("straight_tube")

    # arc: half circle of radius 10, 31 edges of length ~1.01.
    b = Builder()
    n = 31
    start = b.vertex(circle_point(10, 0))
    b.polyline_from(start, [circle_point(10, math.pi * k / n) for k in range(1, n + 1)])
    b.write("arc")

    # y: three branches at 120 degrees.
    dirs = [[math.cos(a), math.sin(a), 0] for a in (math.pi / 2 + 2 * math.pi * k / 3 for k in range(3))]
    star(dirs, 10, 10).write("y")

    # t: bar along x, branch along +y from the middle.
    b = Builder()
    mid = b.vertex([0, 0, 0])
    b.branch(mid, [-1, 0, 0], 10, 10)
    b.branch(mid, [1, 0, 0], 10, 10)
    b.branch(mid, [0, 1, 0], 10, 10)
    b.write("t")

    star([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], 10, 10).write("plus")
    star([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], 10, 10).write("jack")
    star(fibonacci_sphere(7), 8, 8).write("star7")
    star(fibonacci_sphere(12), 8, 8).write("star12")

    # tight: narrow angles at one branching point.
    h = math.radians(12.5)
    up = math.radians(35)
    star([[math.cos(h), math.sin(h), 0], [math.cos(h), -math.sin(h), 0],
          [math.cos(up), 0, math.sin(up)], [-1, 0, 0]], 8, 8).write("tight")

    # ring_arms: 64-gon of radius 10 (edges ~0.98), arms at 0, 90, 180, 270 degrees.
    b = Builder()
    n = 64
    ring = [b.vertex(circle_point(10, 2 * math.pi * k / n)) for k in range(n)]
    for k in range(n):
        b.edge(ring[k], ring[(k + 1) % n])
    for k in range(0, n, n // 4):
        b.branch(ring[k], circle_point(1, 2 * math.pi * k / n), 8, 8)
    b.write("ring_arms")

    # grid3x3: 9 grid points 10 apart, each grid edge split into 7 (length ~1.43).
    b = Builder()
    grid = {(i, j): b.vertex([10 * i, 10 * j, 0]) for j in range(3) for i in range(3)}
    segments = 7
    for j in range(3):
        for i in range(3):
            for di, dj in ((1, 0), (0, 1)):
                if (i + di, j + dj) not in grid:
                    continue
                a, c = grid[(i, j)], grid[(i + di, j + dj)]
                pa, pc = b.vertices[a], b.vertices[c]
                inner = [add(pa, scale(add(pc, scale(pa, -1)), k / segments)) for k in range(1, segments)]
                last = b.polyline_from(a, inner)
                b.edge(last, c)
    b.write("grid3x3")

    # tree: trunk along +z, two children per branch at +-40 degrees, the bending plane turning
    # 90 degrees per level so that the tree is 3-D.
    b = Builder()
    root = b.vertex([0, 0, 0], 1.0)
    angle = math.radians(40)

    def grow(start, direction, side, level):
        r = 0.7 ** level
        end = b.branch(start, direction, 10 * r, 10, r)
        if level == 4:
            return
        # children bend in the plane spanned by the direction and `side`
        axis = normalize(cross(direction, side))
        for sign in (1, -1):
            child = normalize(rotate(direction, axis, sign * angle))
            # the next level bends in the plane perpendicular to this one
            grow(end, child, axis, level + 1)

    grow(root, [0, 0, 1], [1, 0, 0], 0)
    b.write("tree")

    b = Builder()
    start = b.vertex([0, 0, 0], 1.0)
    prev = start
    for k in range(1, 21):
        v = b.vertex([k, 0, 0], 1.0 - 0.8 * k / 20)
        b.edge(prev, v)
        prev = v
    b.write("taper")

    # broom: the forward branches b1, b2 (33 degrees apart) and b3 (58 from b1, 86 from b2),
    # the trunk opposite their sum.
    b1 = [1.0, 0.0, 0.0]
    b2 = [math.cos(math.radians(33)), math.sin(math.radians(33)), 0.0]
    c58, c86 = math.cos(math.radians(58)), math.cos(math.radians(86))
    y = (c86 - c58 * b2[0]) / b2[1]
    b3 = [c58, y, math.sqrt(1 - c58 * c58 - y * y)]
    trunk = normalize(scale(add(add(b1, b2), b3), -1))
    b = Builder()
    centre = b.vertex([0, 0, 0])
    for d in (trunk, b1, b2, b3):
        b.branch(centre, d, 25, 2)
    b.write("broom")

    write_capsule()


def write_capsule(name="capsule", radius=1.0, length=6.0, around=32, rings=24, cap_rings=8):
    """A closed triangle surface: a cylinder along +z from 0 to `length`, hemispherical ends,
    in OFF. Pairs with straight_tube-like skeletons on the z axis."""
    vertices, rows = [], []
    def ring(z, r):
        row = []
        for k in range(around):
            a = 2 * math.pi * k / around
            row.append(len(vertices))
            vertices.append([r * math.cos(a), r * math.sin(a), z])
        rows.append(row)
    for k in range(1, cap_rings):
        th = math.pi / 2 * k / cap_rings
        ring(-radius * math.cos(th), radius * math.sin(th))
    for k in range(rings + 1):
        ring(length * k / rings, radius)
    for k in range(cap_rings - 1, 0, -1):
        th = math.pi / 2 * k / cap_rings
        ring(length + radius * math.cos(th), radius * math.sin(th))
    bottom, top = len(vertices), len(vertices) + 1
    vertices += [[0, 0, -radius], [0, 0, length + radius]]
    faces = []
    for a, b in zip(rows, rows[1:]):
        for k in range(around):
            k1 = (k + 1) % around
            faces.append([a[k], a[k1], b[k1]])
            faces.append([a[k], b[k1], b[k]])
    for k in range(around):
        k1 = (k + 1) % around
        faces.append([bottom, rows[0][k1], rows[0][k]])
        faces.append([top, rows[-1][k], rows[-1][k1]])
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), name + ".off")
    with open(path, "w") as f:
        f.write("OFF\n# %s: made by make.py\n%d %d 0\n" % (name, len(vertices), len(faces)))
        for v in vertices:
            f.write("%.9g %.9g %.9g\n" % tuple(v))
        for t in faces:
            f.write("3 %d %d %d\n" % tuple(t))


if __name__ == "__main__":
    main()
