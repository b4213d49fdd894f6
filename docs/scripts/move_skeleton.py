"""Writes a rigidly moved and uniformly scaled copy of a CGoGN .cgr / .cg or a Livesu .skel
skeleton, and prints the scale (a file without radii is meshed with `--radius` 0.05 times
it).

usage: python3 docs/scripts/move_skeleton.py IN OUT SEED

The rotation is drawn uniformly (a random unit quaternion), the scale from 0.37, 2.9 and
13, the translation from [-5, 5]^3, all from SEED; radii are scaled too. README's
measurements of moved copies name the seeds.
"""

import math
import random
import sys


def main():
    src, out, seed = sys.argv[1], sys.argv[2], int(sys.argv[3])
    rng = random.Random(seed)
    u1, u2, u3 = rng.random(), rng.random(), rng.random()
    x = math.sqrt(1 - u1) * math.sin(2 * math.pi * u2)
    y = math.sqrt(1 - u1) * math.cos(2 * math.pi * u2)
    z = math.sqrt(u1) * math.sin(2 * math.pi * u3)
    w = math.sqrt(u1) * math.cos(2 * math.pi * u3)
    rot = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    scale = rng.choice([0.37, 2.9, 13.0])
    shift = [rng.uniform(-5, 5) for _ in range(3)]
    def move(p):
        return [
            scale * sum(rot[i][j] * p[j] for j in range(3)) + shift[i] for i in range(3)
        ]

    if src.endswith(".skel"):
        # A header line, the vertex count, then "ID x y z radius #neighbours neighbours...".
        with open(src) as f, open(out, "w") as g:
            for n, line in enumerate(f):
                tokens = line.split()
                if n < 2 or len(tokens) < 5:
                    g.write(line)
                    continue
                p = move([float(a) for a in tokens[1:4]])
                r = scale * float(tokens[4])
                g.write(" ".join([tokens[0]] + [repr(a) for a in p + [r]] + tokens[5:]) + "\n")
        print(scale)
        return
    with open(src) as f, open(out, "w") as g:
        for line in f:
            tokens = line.split()
            if tokens and tokens[0] == "v":
                p = [float(a) for a in tokens[1:4]]
                radii = [scale * float(a) for a in tokens[4:]]
                g.write("v " + " ".join(repr(a) for a in move(p) + radii) + "\n")
            else:
                g.write(line)
    print(scale)


if __name__ == "__main__":
    main()
