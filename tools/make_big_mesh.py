#!/usr/bin/env python3
"""Writes a finely tessellated torus with about FACES triangles, for the limits benchmark.

    python3 tools/make_big_mesh.py OUT.ply [--faces 10000000]
    python3 tools/make_big_mesh.py OUT.stl [--faces 10000000]

The torus is closed and watertight (2 * major * minor triangles over major * minor vertices), so
every build stage can run on it. Binary little-endian PLY (indexed, about 19 bytes per face) or
binary STL (unindexed, 50 bytes per face), by the extension. Standard library only; the output
is meant for /tmp, never for the repository.
"""
import argparse
import math
import struct
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out")
    ap.add_argument("--faces", type=int, default=10_000_000)
    ap.add_argument("--major-radius", type=float, default=0.05, help="metres")
    ap.add_argument("--minor-radius", type=float, default=0.02, help="metres")
    a = ap.parse_args()
    # 2 * major * minor = faces, with major : minor = 5 : 4 so triangles are roughly even.
    minor = max(3, int(round(math.sqrt(a.faces / 2 * 4 / 5))))
    major = max(3, int(round(a.faces / 2 / minor)))
    big, small = a.major_radius, a.minor_radius
    cu = [math.cos(2 * math.pi * i / major) for i in range(major)]
    su = [math.sin(2 * math.pi * i / major) for i in range(major)]
    cv = [math.cos(2 * math.pi * j / minor) for j in range(minor)]
    sv = [math.sin(2 * math.pi * j / minor) for j in range(minor)]

    def vertex(i, j):
        r = big + small * cv[j]
        return (r * cu[i], r * su[i], small * sv[j])

    def ring_faces(i):
        i1 = (i + 1) % major
        for j in range(minor):
            j1 = (j + 1) % minor
            a_, b_ = i * minor + j, i * minor + j1
            c_, d_ = i1 * minor + j, i1 * minor + j1
            yield (a_, c_, b_)
            yield (b_, c_, d_)

    nfaces = 2 * major * minor
    with open(a.out, "wb") as out:
        if a.out.endswith(".ply"):
            out.write(
                (
                    "ply\nformat binary_little_endian 1.0\ncomment torus from tools/make_big_mesh.py\n"
                    f"element vertex {major * minor}\nproperty float x\nproperty float y\nproperty float z\n"
                    f"element face {nfaces}\nproperty list uchar int vertex_indices\nend_header\n"
                ).encode()
            )
            vs = struct.Struct("<3f")
            for i in range(major):
                out.write(b"".join(vs.pack(*vertex(i, j)) for j in range(minor)))
            fs = struct.Struct("<B3i")
            for i in range(major):
                out.write(b"".join(fs.pack(3, *f) for f in ring_faces(i)))
        elif a.out.endswith(".stl"):
            out.write(b"binary torus from tools/make_big_mesh.py".ljust(80, b" "))
            out.write(struct.pack("<I", nfaces))
            ts = struct.Struct("<12fH")
            for i in range(major):
                ring = [vertex(i, j) for j in range(minor)] + [vertex((i + 1) % major, j) for j in range(minor)]
                chunk = []
                for a_, b_, c_ in ring_faces(i):
                    p = [ring[k - i * minor] if k // minor == i else ring[minor + k % minor] for k in (a_, b_, c_)]
                    chunk.append(ts.pack(0, 0, 0, *p[0], *p[1], *p[2], 0))
                out.write(b"".join(chunk))
        else:
            sys.exit("the output must end in .ply or .stl")
    print(f"{a.out}: {major * minor} vertices, {nfaces} faces ({major} x {minor} torus)")


if __name__ == "__main__":
    main()
