#!/usr/bin/env python3
"""Writes dexnet's own small test meshes.

What it makes
  fixtures/meshes/    closed, consistently oriented (counter-clockwise seen from outside, so the
                      normals point outward), watertight meshes in metres: boxes, cylinders,
                      icospheres, capsules, tori, a mug with a handle and a bottle, spread over
                      OBJ, OFF, PLY (ascii and binary_little_endian) and STL (ascii and binary).
                      manifest.json gives, for every file, the exact analytic parameters, the
                      placement (every analytic shape is centred at the origin with its axis along
                      z), counts, volumes and how far the tessellation lies from the analytic
                      surface, so tests can set their tolerances.
  fixtures/formats/   one cube (side 0.05 m, centred at the origin) in every supported format:
                      cube.obj (6 quads), cube.off (6 quads), cube_ascii.ply (6 quads),
                      cube_le.ply and cube_be.ply (12 triangles), cube_ascii.stl, cube_bin.stl
                      (12 triangles), cube.wrl (6 quads, in the layout of KiCad's models). All of them hold the same geometry; manifest.json there lists
                      the canonical vertices and triangles.
  The mug is two closed shells (cup and handle) whose solids overlap inside the cup wall, so its
  surface self-intersects there; its manifest entry says how to treat that.

How to rerun
  python3 tools/make_fixtures.py       (from the repository root; Python 3.11, standard library)
  It deletes and rewrites the mesh files in fixtures/meshes and fixtures/formats. The output is
  deterministic: every coordinate is rounded to float32 before it is written (so ascii and binary
  files hold the same numbers), ascii files print the shortest decimal that reads back to that
  float32, and derived numbers in the manifests are rounded to 10 significant digits.
"""

import hashlib
import json
import math
import os
import struct

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MESH_DIR = os.path.join(ROOT, "fixtures", "meshes")
FORMAT_DIR = os.path.join(ROOT, "fixtures", "formats")
GENERATOR = "tools/make_fixtures.py"
MESH_EXTENSIONS = (".obj", ".off", ".ply", ".stl", ".wrl")


# ----------------------------------------------------------------------------------------------
# Numbers
# ----------------------------------------------------------------------------------------------

def f32(x):
    """x rounded to the nearest float32 (as a Python float); -0.0 and tiny trig noise become 0."""
    if abs(x) < 1e-12:
        return 0.0
    y = struct.unpack("<f", struct.pack("<f", x))[0]
    return 0.0 if y == 0.0 else y


def fmt(x):
    """Shortest fixed-point decimal that reads back to the float32 x (no exponent, no '-0')."""
    if x == 0.0:
        return "0"
    for digits in range(1, 40):
        s = "%.*f" % (digits, x)
        if f32(float(s)) == x:
            s = s.rstrip("0").rstrip(".")
            return s
    raise ValueError(x)


def rnd(x):
    """Derived quantity for a manifest: 10 significant digits, stable across libm versions."""
    return float("%.10g" % x)


def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def norm(a):
    return math.sqrt(dot(a, a))


def unit_circle(j, n):
    """(cos, sin) of 2*pi*j/n, with exact zeros and ones at the quarter turns."""
    j %= n
    if (4 * j) % n == 0:
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[4 * j // n]
    a = 2.0 * math.pi * j / n
    return math.cos(a), math.sin(a)


def closest_point_on_triangle(p, a, b, c):
    """Closest point of triangle abc to p (Ericson, Real-Time Collision Detection 5.1.5)."""
    ab, ac, ap = sub(b, a), sub(c, a), sub(p, a)
    d1, d2 = dot(ab, ap), dot(ac, ap)
    if d1 <= 0 and d2 <= 0:
        return a
    bp = sub(p, b)
    d3, d4 = dot(ab, bp), dot(ac, bp)
    if d3 >= 0 and d4 <= d3:
        return b
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        return add(a, scale(ab, d1 / (d1 - d3)))
    cp = sub(p, c)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    if d6 >= 0 and d5 <= d6:
        return c
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        return add(a, scale(ac, d2 / (d2 - d6)))
    va = d3 * d6 - d5 * d4
    if va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:
        return add(b, scale(sub(c, b), (d4 - d3) / ((d4 - d3) + (d5 - d6))))
    denom = 1.0 / (va + vb + vc)
    v, w = vb * denom, vc * denom
    return add(a, add(scale(ab, v), scale(ac, w)))


# ----------------------------------------------------------------------------------------------
# Meshes
# ----------------------------------------------------------------------------------------------

class Mesh:
    """Vertices (float32-rounded tuples) and faces (tuples of indices, counter-clockwise)."""

    def __init__(self):
        self.vertices = []
        self.faces = []

    def add_vertex(self, p):
        self.vertices.append(tuple(f32(c) for c in p))
        return len(self.vertices) - 1

    def append(self, other):
        base = len(self.vertices)
        self.vertices.extend(other.vertices)
        self.faces.extend(tuple(i + base for i in f) for f in other.faces)

    def triangles(self):
        """Faces fan-triangulated: (a, b, c, d) -> (a, b, c), (a, c, d)."""
        out = []
        for f in self.faces:
            for k in range(1, len(f) - 1):
                out.append((f[0], f[k], f[k + 1]))
        return out

    def signed_volume(self):
        v = 0.0
        for a, b, c in self.triangles():
            v += dot(self.vertices[a], cross(self.vertices[b], self.vertices[c]))
        return v / 6.0

    def area(self):
        s = 0.0
        for a, b, c in self.triangles():
            pa, pb, pc = self.vertices[a], self.vertices[b], self.vertices[c]
            s += 0.5 * norm(cross(sub(pb, pa), sub(pc, pa)))
        return s

    def bbox(self):
        return ([min(v[i] for v in self.vertices) for i in range(3)],
                [max(v[i] for v in self.vertices) for i in range(3)])

    def check_closed(self):
        """Every directed edge exactly once and its reverse exactly once."""
        seen = {}
        for f in self.faces:
            for k in range(len(f)):
                e = (f[k], f[(k + 1) % len(f)])
                seen[e] = seen.get(e, 0) + 1
        for (a, b), count in seen.items():
            if count != 1 or seen.get((b, a)) != 1:
                raise AssertionError("edge %d-%d is not shared by exactly two opposite faces" % (a, b))


def box_mesh(half, cells):
    """Axis-aligned box with half extents `half`, each face split into a grid of `cells` quads."""
    mesh = Mesh()
    index = {}

    def vid(ijk):
        if ijk not in index:
            # (2i - n) / n is exactly antisymmetric in i, so the box is exactly centred.
            index[ijk] = mesh.add_vertex(
                tuple(half[a] * ((2 * ijk[a] - cells[a]) / cells[a]) for a in range(3)))
        return index[ijk]

    for a in range(3):
        for s in (-1, 1):
            u, v = (a + 1) % 3, (a + 2) % 3  # e_u x e_v = e_a
            if s < 0:
                u, v = v, u
            for i in range(cells[u]):
                for j in range(cells[v]):
                    quad = []
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        ijk = [0, 0, 0]
                        ijk[a] = cells[a] if s > 0 else 0
                        ijk[u], ijk[v] = i + di, j + dj
                        quad.append(vid(tuple(ijk)))
                    mesh.faces.append(tuple(quad))
    return mesh


def triangulate(mesh):
    out = Mesh()
    out.vertices = list(mesh.vertices)
    out.faces = mesh.triangles()
    return out


def revolve(profile, n):
    """Surface of revolution about z of a polyline profile [(rho, z), ...] that starts and ends on
    the axis (rho == 0). The profile runs so that the solid lies on its left in the (rho, z)
    half-plane (e.g. bottom centre -> outwards -> up -> top centre); faces then point outward."""
    assert profile[0][0] == 0.0 and profile[-1][0] == 0.0
    mesh = Mesh()
    rings = []
    for rho, z in profile:
        if rho == 0.0:
            rings.append([mesh.add_vertex((0.0, 0.0, z))])
        else:
            ring = []
            for j in range(n):
                c, s = unit_circle(j, n)
                ring.append(mesh.add_vertex((rho * c, rho * s, z)))
            rings.append(ring)
    for a, b in zip(rings, rings[1:]):
        for j in range(n):
            k = (j + 1) % n
            if len(a) == 1 and len(b) == 1:
                raise ValueError("two consecutive profile points on the axis")
            if len(a) == 1:
                mesh.faces.append((a[0], b[k], b[j]))
            elif len(b) == 1:
                mesh.faces.append((a[j], a[k], b[0]))
            else:
                mesh.faces.append((a[j], a[k], b[k]))
                mesh.faces.append((a[j], b[k], b[j]))
    return mesh


def revolve_vertex_deviation(mesh, profile, n, first=0):
    """Largest distance of the vertices written by revolve(profile, n) from their exact places."""
    worst, i = 0.0, first
    for rho, z in profile:
        for _ in range(1 if rho == 0.0 else n):
            for v in (mesh.vertices[i], tuple(float(fmt(c)) for c in mesh.vertices[i])):
                worst = max(worst, math.hypot(math.hypot(v[0], v[1]) - rho, v[2] - z))
            i += 1
    return worst


def cylinder_profile(r, h, cap_rings, side_rings):
    prof = [(0.0, -h / 2)]
    prof += [(r * k / cap_rings, -h / 2) for k in range(1, cap_rings + 1)]
    prof += [(r, h * (2 * m - side_rings) / (2 * side_rings)) for m in range(1, side_rings + 1)]
    prof += [(r * k / cap_rings, h / 2) for k in range(cap_rings - 1, 0, -1)]
    prof.append((0.0, h / 2))
    return prof


def capsule_profile(r, length, cap_bands, side_bands):
    """Hemisphere latitudes at polar angles (pi/2) k / cap_bands; the equators are at z = +-L/2."""
    half = length / 2
    prof = []
    for k in range(cap_bands, 0, -1):  # bottom pole up to just below the equator
        t = (math.pi / 2) * (cap_bands - k) / cap_bands  # angle from the bottom pole
        prof.append((r * math.sin(t), -half - r * math.cos(t)))
    prof[0] = (0.0, -half - r)
    prof += [(r, length * (m - side_bands / 2) / side_bands) for m in range(0, side_bands + 1)]
    for k in range(1, cap_bands + 1):
        t = (math.pi / 2) * (cap_bands - k) / cap_bands  # angle from the top pole
        prof.append((r * math.sin(t), half + r * math.cos(t)))
    prof[-1] = (0.0, half + r)
    return [(0.0 if abs(p) < 1e-15 else p, z) for p, z in prof]


def icosphere(r, level):
    t = (1.0 + math.sqrt(5.0)) / 2.0
    base = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
            (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    pts = [scale(p, 1.0 / norm(p)) for p in base]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
             (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
             (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(level):
        cache = {}

        def mid(i, j):
            key = (min(i, j), max(i, j))
            if key not in cache:
                m = scale(add(pts[i], pts[j]), 0.5)
                pts.append(scale(m, 1.0 / norm(m)))
                cache[key] = len(pts) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    mesh = Mesh()
    for p in pts:
        mesh.add_vertex(scale(p, r))
    mesh.faces = faces
    return mesh


def torus_mesh(R, r, n_major, n_minor):
    """Torus about z: ((R + r cos v) cos u, (R + r cos v) sin u, r sin v)."""
    mesh = Mesh()
    for i in range(n_major):
        cu, su = unit_circle(i, n_major)
        for j in range(n_minor):
            cv, sv = unit_circle(j, n_minor)
            rho = R + r * cv
            mesh.add_vertex((rho * cu, rho * su, r * sv))
    vid = lambda i, j: (i % n_major) * n_minor + (j % n_minor)
    for i in range(n_major):
        for j in range(n_minor):
            a, b, c, d = vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)
            mesh.faces += [(a, b, c), (a, c, d)]
    return mesh


def handle_mesh(centre_x, R, r, angle, n_along, n_around):
    """Tube of radius r around the arc (centre_x + R cos a, 0, R sin a), a in [-angle, angle],
    closed by flat end caps (a fan around the end of the centre line)."""
    mesh = Mesh()
    rings = []
    centres = []
    for i in range(n_along + 1):
        a = -angle + 2.0 * angle * i / n_along
        ca, sa = math.cos(a), math.sin(a)
        centres.append((centre_x + R * ca, 0.0, R * sa))
        ring = []
        for j in range(n_around):
            cb, sb = unit_circle(j, n_around)
            # cos b * radial(a) + sin b * y, radial(a) = (cos a, 0, sin a)
            ring.append(mesh.add_vertex((centre_x + (R + r * cb) * ca, r * sb, (R + r * cb) * sa)))
        rings.append(ring)
    for a_ring, b_ring in zip(rings, rings[1:]):
        for j in range(n_around):
            k = (j + 1) % n_around
            mesh.faces.append((a_ring[j], a_ring[k], b_ring[k]))
            mesh.faces.append((a_ring[j], b_ring[k], b_ring[j]))
    start = mesh.add_vertex(centres[0])
    end = mesh.add_vertex(centres[-1])
    for j in range(n_around):
        k = (j + 1) % n_around
        mesh.faces.append((start, rings[0][k], rings[0][j]))
        mesh.faces.append((end, rings[-1][j], rings[-1][k]))
    return mesh, n_along * n_around * 2


# ----------------------------------------------------------------------------------------------
# Analytic signed distances (negative inside) and tessellation error
# ----------------------------------------------------------------------------------------------

def sdf_torus(p, R, r, centre=(0.0, 0.0, 0.0), axis="z"):
    x, y, z = sub(p, centre)
    if axis == "y":  # major circle in the xz-plane
        y, z = z, y
    return math.hypot(math.hypot(x, y) - R, z) - r


def sampled_max_abs(mesh, sdf, tris=None, level=12, refine_top=24, refine_level=60):
    """max |sdf| over a barycentric grid on every triangle, then a finer grid on the worst ones."""
    verts = mesh.vertices
    tris = mesh.triangles() if tris is None else tris

    def tri_max(t, lv):
        a, b, c = (verts[i] for i in t)
        best = 0.0
        for i in range(lv + 1):
            for j in range(lv + 1 - i):
                k = lv - i - j
                p = ((a[0] * i + b[0] * j + c[0] * k) / lv, (a[1] * i + b[1] * j + c[1] * k) / lv,
                     (a[2] * i + b[2] * j + c[2] * k) / lv)
                best = max(best, abs(sdf(p)))
        return best

    scores = sorted(((tri_max(t, level), n) for n, t in enumerate(tris)), reverse=True)
    best = scores[0][0]
    for _, n in scores[:refine_top]:
        best = max(best, tri_max(tris[n], refine_level))
    return best


def max_vertex_distance(mesh, sdf, vertex_ids=None):
    """Over the vertices read either as float32 or as the decimals the ascii files print."""
    ids = range(len(mesh.vertices)) if vertex_ids is None else vertex_ids
    worst = 0.0
    for i in ids:
        v = mesh.vertices[i]
        worst = max(worst, abs(sdf(v)), abs(sdf(tuple(float(fmt(c)) for c in v))))
    return worst


def sphere_part_deviation(mesh, tris, centre, r):
    """For triangles whose corners lie on a sphere: every point is inside the ball, so the largest
    distance to the sphere is r - dist(centre, triangle), computed exactly."""
    worst = 0.0
    for t in tris:
        a, b, c = (mesh.vertices[i] for i in t)
        q = closest_point_on_triangle(centre, a, b, c)
        worst = max(worst, r - norm(sub(q, centre)))
    return worst


def side_part_deviation(mesh, tris, r):
    """For triangles whose corners lie on the cylinder rho = r (and inside the solid): the largest
    distance to the surface is at most r - min rho over the triangle, computed exactly from the
    triangle's projection onto the xy-plane."""
    worst = 0.0
    for t in tris:
        a, b, c = ((mesh.vertices[i][0], mesh.vertices[i][1], 0.0) for i in t)
        q = closest_point_on_triangle((0.0, 0.0, 0.0), a, b, c)
        worst = max(worst, r - norm(q))
    return worst


# ----------------------------------------------------------------------------------------------
# Writers
# ----------------------------------------------------------------------------------------------

HEADER = "dexnet test fixture written by %s; units: metres" % GENERATOR


def write_obj(path, mesh, name):
    lines = ["# %s" % HEADER, "# %s: %d vertices, %d faces" % (name, len(mesh.vertices), len(mesh.faces)),
             "o %s" % name]
    lines += ["v %s %s %s" % tuple(fmt(c) for c in v) for v in mesh.vertices]
    lines += ["f " + " ".join(str(i + 1) for i in f) for f in mesh.faces]
    with open(path, "w", newline="\n") as fh:
        fh.write("\n".join(lines) + "\n")


def write_off(path, mesh, name):
    lines = ["OFF", "%d %d 0" % (len(mesh.vertices), len(mesh.faces))]
    lines += ["%s %s %s" % tuple(fmt(c) for c in v) for v in mesh.vertices]
    lines += ["%d " % len(f) + " ".join(str(i) for i in f) for f in mesh.faces]
    with open(path, "w", newline="\n") as fh:
        fh.write("\n".join(lines) + "\n")


def write_ply(path, mesh, name, encoding):
    header = ["ply", "format %s 1.0" % encoding, "comment %s" % HEADER, "comment object %s" % name,
              "element vertex %d" % len(mesh.vertices), "property float x", "property float y",
              "property float z", "element face %d" % len(mesh.faces),
              "property list uchar int vertex_indices", "end_header"]
    if encoding == "ascii":
        lines = header + ["%s %s %s" % tuple(fmt(c) for c in v) for v in mesh.vertices]
        lines += ["%d " % len(f) + " ".join(str(i) for i in f) for f in mesh.faces]
        with open(path, "w", newline="\n") as fh:
            fh.write("\n".join(lines) + "\n")
        return
    e = {"binary_little_endian": "<", "binary_big_endian": ">"}[encoding]
    out = bytearray(("\n".join(header) + "\n").encode("ascii"))
    for v in mesh.vertices:
        out += struct.pack(e + "3f", *v)
    for f in mesh.faces:
        out += struct.pack(e + "B%di" % len(f), len(f), *f)
    with open(path, "wb") as fh:
        fh.write(bytes(out))


def facet_normal(p, q, s):
    n = cross(sub(q, p), sub(s, p))
    length = norm(n)
    return tuple(f32(c / length) for c in n) if length > 0 else (0.0, 0.0, 0.0)


def write_stl_ascii(path, mesh, name):
    lines = ["solid %s" % name]
    for a, b, c in mesh.triangles():
        p, q, s = mesh.vertices[a], mesh.vertices[b], mesh.vertices[c]
        lines.append("  facet normal %s %s %s" % tuple(fmt(x) for x in facet_normal(p, q, s)))
        lines.append("    outer loop")
        for v in (p, q, s):
            lines.append("      vertex %s %s %s" % tuple(fmt(x) for x in v))
        lines.append("    endloop")
        lines.append("  endfacet")
    lines.append("endsolid %s" % name)
    with open(path, "w", newline="\n") as fh:
        fh.write("\n".join(lines) + "\n")


def write_stl_binary(path, mesh, name):
    # The 80-byte header must not begin with "solid", or readers may take the file for ascii.
    header = ("dexnet fixture %s (%s), metres" % (name, GENERATOR)).encode("ascii")
    assert len(header) <= 80 and not header.lower().startswith(b"solid")
    tris = mesh.triangles()
    out = bytearray(header.ljust(80, b" "))
    out += struct.pack("<I", len(tris))
    for a, b, c in tris:
        p, q, s = mesh.vertices[a], mesh.vertices[b], mesh.vertices[c]
        out += struct.pack("<12fH", *facet_normal(p, q, s), *p, *q, *s, 0)
    with open(path, "wb") as fh:
        fh.write(bytes(out))


def write_wrl(path, mesh, name):
    # Laid out as KiCad's packages3d models are: a first shape that only defines a material,
    # then a face set with its coordIndex before its coord, using that material.
    lines = ["#VRML V2.0 utf8", "# %s" % HEADER, "# %s" % name,
             "Shape {", "  appearance Appearance { material DEF GREY Material {",
             "    diffuseColor 0.5 0.5 0.5", "  } }", "}",
             "Shape { geometry IndexedFaceSet", "{ creaseAngle 0.50 coordIndex [%s]" %
             ",".join(",".join(str(i) for i in f) + ",-1" for f in mesh.faces),
             "coord Coordinate { point [%s]" %
             ",".join("%s %s %s" % tuple(fmt(c) for c in v) for v in mesh.vertices),
             "}}", "appearance Appearance { material USE GREY }", "}"]
    with open(path, "w", newline="\n") as fh:
        fh.write("\n".join(lines) + "\n")


FORMATS = {
    "obj": ("obj", "ascii", lambda p, m, n: write_obj(p, m, n)),
    "off": ("off", "ascii", lambda p, m, n: write_off(p, m, n)),
    "ply_ascii": ("ply", "ascii", lambda p, m, n: write_ply(p, m, n, "ascii")),
    "ply_le": ("ply", "binary_little_endian", lambda p, m, n: write_ply(p, m, n, "binary_little_endian")),
    "ply_be": ("ply", "binary_big_endian", lambda p, m, n: write_ply(p, m, n, "binary_big_endian")),
    "stl_ascii": ("stl", "ascii", lambda p, m, n: write_stl_ascii(p, m, n)),
    "stl_bin": ("stl", "binary", lambda p, m, n: write_stl_binary(p, m, n)),
    "wrl": ("wrl", "ascii", lambda p, m, n: write_wrl(p, m, n)),
}


def write_mesh(directory, filename, mesh, kind):
    fmt_name, encoding, writer = FORMATS[kind]
    assert filename.endswith("." + fmt_name)
    path = os.path.join(directory, filename)
    writer(path, mesh, filename.rsplit(".", 1)[0])
    with open(path, "rb") as fh:
        data = fh.read()
    return {"format": fmt_name, "encoding": encoding, "bytes": len(data),
            "sha256": hashlib.sha256(data).hexdigest()}


# ----------------------------------------------------------------------------------------------
# The fixture set
# ----------------------------------------------------------------------------------------------

def common_entry(filename, shape, mesh, kind):
    tris = mesh.triangles()
    face_sizes = sorted(set(len(f) for f in mesh.faces))
    lo, hi = mesh.bbox()
    assert mesh.signed_volume() > 0, filename
    entry = {"file": filename, "shape": shape}
    entry.update(write_mesh(MESH_DIR, filename, mesh, kind))
    stl = entry["format"] == "stl"
    entry.update({
        "face_type": "quads" if face_sizes == [4] else "triangles",
        "vertices": None if stl else len(mesh.vertices),
        "distinct_vertices": len(set(mesh.vertices)),
        "faces": len(mesh.faces),
        "triangles": len(tris),
        "bbox_min": [float(fmt(c)) for c in lo],
        "bbox_max": [float(fmt(c)) for c in hi],
        "mesh_volume": rnd(mesh.signed_volume()),
        "mesh_area": rnd(mesh.area()),
    })
    return entry


def make_box(filename, kind, size_cm, cells_per_cm=1):
    full = tuple(s / 100.0 for s in size_cm)
    half = tuple(s / 200.0 for s in size_cm)
    cells = tuple(int(round(s * cells_per_cm)) for s in size_cm)
    mesh = box_mesh(half, cells)
    if kind != "obj":
        mesh = triangulate(mesh)
    mesh.check_closed()

    def sdf(p):
        q = [abs(p[i]) - half[i] for i in range(3)]
        outside = math.sqrt(sum(max(c, 0.0) ** 2 for c in q))
        return outside + min(max(q), 0.0)

    e = common_entry(filename, "box", mesh, kind)
    e["parameters"] = {"half_extents": list(half), "size": list(full)}
    e["placement"] = "centred at the origin, faces perpendicular to x, y, z"
    e["analytic_volume"] = rnd(8 * half[0] * half[1] * half[2])
    e["tessellation"] = {"grid_cells": list(cells), "note": "each face is a grid of planar cells"
                         + ("" if kind == "obj" else ", each split into two triangles")}
    e["max_vertex_deviation"] = rnd(max_vertex_distance(mesh, sdf))
    e["max_surface_deviation"] = e["max_vertex_deviation"]
    e["surface_deviation_method"] = "exact: the faces lie in the box faces (float32 rounding only)"
    return e


def make_sphere(filename, kind, r, level):
    mesh = icosphere(r, level)
    mesh.check_closed()
    e = common_entry(filename, "sphere", mesh, kind)
    e["parameters"] = {"radius": r}
    e["placement"] = "centred at the origin"
    e["analytic_volume"] = rnd(4.0 / 3.0 * math.pi * r ** 3)
    e["tessellation"] = {"kind": "icosphere", "subdivisions": level,
                         "note": "vertices on the sphere, every face inside it"}
    e["max_vertex_deviation"] = rnd(max_vertex_distance(mesh, lambda p: norm(p) - r))
    e["max_surface_deviation"] = rnd(sphere_part_deviation(mesh, mesh.triangles(), (0.0, 0.0, 0.0), r)
                                     + e["max_vertex_deviation"])
    e["surface_deviation_method"] = "exact: r - distance(centre, triangle), maximised over triangles"
    return e


def make_cylinder(filename, kind, r, h, segments, cap_rings, side_rings):
    mesh = revolve(cylinder_profile(r, h, cap_rings, side_rings), segments)
    mesh.check_closed()

    def sdf(p):
        dx, dz = math.hypot(p[0], p[1]) - r, abs(p[2]) - h / 2
        return math.hypot(max(dx, 0.0), max(dz, 0.0)) + min(max(dx, dz), 0.0)

    tris = mesh.triangles()
    side = [t for t in tris if not all(abs(abs(mesh.vertices[i][2]) - h / 2) < 1e-9 for i in t)]
    e = common_entry(filename, "cylinder", mesh, kind)
    e["parameters"] = {"radius": r, "height": h}
    e["placement"] = "centred at the origin, axis along z, caps at z = -height/2 and +height/2"
    e["analytic_volume"] = rnd(math.pi * r * r * h)
    e["tessellation"] = {"segments": segments, "cap_rings": cap_rings, "side_rings": side_rings,
                         "note": "vertices on the surface; side is an inscribed prism, caps are flat"}
    e["max_vertex_deviation"] = rnd(max_vertex_distance(mesh, sdf))
    e["max_surface_deviation"] = rnd(side_part_deviation(mesh, side, r) + e["max_vertex_deviation"])
    e["surface_deviation_method"] = "exact: r - min radius over side triangles = r (1 - cos(pi/segments))"
    e["sagitta"] = rnd(r * (1 - math.cos(math.pi / segments)))
    return e


def make_capsule(filename, kind, r, length, segments, cap_bands, side_bands):
    mesh = revolve(capsule_profile(r, length, cap_bands, side_bands), segments)
    mesh.check_closed()
    half = length / 2

    def sdf(p):
        z = min(max(p[2], -half), half)
        return norm((p[0], p[1], p[2] - z)) - r

    tris = mesh.triangles()
    zs = lambda t: [mesh.vertices[i][2] for i in t]
    top = [t for t in tris if min(zs(t)) >= half - 1e-9]
    bottom = [t for t in tris if max(zs(t)) <= -half + 1e-9]
    caps = set(top) | set(bottom)
    side = [t for t in tris if t not in caps]
    dev = max(sphere_part_deviation(mesh, top, (0.0, 0.0, half), r),
              sphere_part_deviation(mesh, bottom, (0.0, 0.0, -half), r),
              side_part_deviation(mesh, side, r))
    e = common_entry(filename, "capsule", mesh, kind)
    e["parameters"] = {"radius": r, "segment_length": length,
                       "segment": [[0.0, 0.0, -half], [0.0, 0.0, half]]}
    e["placement"] = ("centred at the origin, axis along z; the points within `radius` of the "
                      "segment from (0,0,-L/2) to (0,0,L/2); total length L + 2 radius")
    e["analytic_volume"] = rnd(math.pi * r * r * length + 4.0 / 3.0 * math.pi * r ** 3)
    e["tessellation"] = {"segments": segments, "hemisphere_bands": cap_bands, "side_bands": side_bands,
                         "note": "latitude/longitude grid, vertices on the surface, faces inside"}
    e["max_vertex_deviation"] = rnd(max_vertex_distance(mesh, sdf))
    e["max_surface_deviation"] = rnd(dev + e["max_vertex_deviation"])
    e["surface_deviation_method"] = ("exact: hemisphere triangles r - distance(centre, triangle), "
                                     "side triangles r - min radius")
    return e


def make_torus(filename, kind, R, r, n_major, n_minor):
    mesh = torus_mesh(R, r, n_major, n_minor)
    mesh.check_closed()
    sdf = lambda p: sdf_torus(p, R, r)
    e = common_entry(filename, "torus", mesh, kind)
    e["parameters"] = {"major_radius": R, "minor_radius": r}
    e["placement"] = "centred at the origin, axis along z (the major circle lies in the xy-plane)"
    e["analytic_volume"] = rnd(2.0 * math.pi ** 2 * R * r * r)
    e["tessellation"] = {"major_segments": n_major, "minor_segments": n_minor,
                         "note": "vertices on the surface; faces dip inside on the outer side and "
                                 "bulge outside (into the hole) on the inner side"}
    e["max_vertex_deviation"] = rnd(max_vertex_distance(mesh, sdf))
    e["max_surface_deviation"] = rnd(sampled_max_abs(mesh, sdf) + e["max_vertex_deviation"])
    e["surface_deviation_method"] = ("sampled: |sdf| on a 12-step barycentric grid on every triangle, "
                                     "60-step grid on the 24 worst")
    return e


def make_mug(filename, kind):
    ro, wall, height, bottom = 0.04, 0.006, 0.10, 0.008
    ri = ro - wall
    z0, z1 = -height / 2, height / 2
    zb = z0 + bottom
    segments = 48
    profile = ([(0.0, z0), (0.01, z0), (0.02, z0), (0.03, z0), (ro, z0)]
               + [(ro, z0 + height * k / 5) for k in range(1, 6)]
               + [(ro - wall / 2, z1), (ri, z1)]
               + [(ri, z1 - (z1 - zb) * k / 5) for k in range(1, 6)]
               + [(ri * k / 4, zb) for k in range(3, 0, -1)] + [(0.0, zb)])
    profile = [(rnd(p), rnd(z)) for p, z in profile]
    body = revolve(profile, segments)
    body.check_closed()

    # Handle: a torus segment in the xz-plane whose centre line ends in the middle of the wall.
    h_centre_x, h_R, h_r = 0.055, 0.03, 0.0035
    end_x = ro - wall / 2
    angle = math.acos((end_x - h_centre_x) / h_R)
    handle, tube_tris = handle_mesh(h_centre_x, h_R, h_r, angle, 24, 12)
    handle.check_closed()
    # The caps must sit inside the wall and nothing of the handle may reach into the cavity.
    for v in handle.vertices:
        rho = math.hypot(v[0], v[1])
        assert rho > ri + 0.0005, v
    for v in handle.vertices[:12] + handle.vertices[-2 - 12:]:  # end rings and cap centres
        assert ri + 0.0005 < math.hypot(v[0], v[1]) < ro - 0.0005, v
    body_volume, handle_volume = body.signed_volume(), handle.signed_volume()
    assert body_volume > 0 and handle_volume > 0

    mesh = Mesh()
    mesh.append(body)
    body_vertices = len(mesh.vertices)
    body_faces = len(mesh.faces)
    mesh.append(handle)
    mesh.check_closed()

    handle_tris = mesh.triangles()[body_faces:body_faces + tube_tris]
    sdf_handle = lambda p: sdf_torus(p, h_R, h_r, centre=(h_centre_x, 0.0, 0.0), axis="y")
    e = common_entry(filename, "mug", mesh, kind)
    e["parameters"] = {
        "outer_radius": ro, "inner_radius": rnd(ri), "height": height, "bottom_thickness": bottom,
        "profile_rho_z": [list(p) for p in profile], "profile_segments": segments,
        "handle": {"kind": "torus segment with flat end caps", "plane": "xz (y = 0)",
                   "centre": [h_centre_x, 0.0, 0.0], "major_radius": h_R, "minor_radius": h_r,
                   "angle_range_deg": [rnd(-math.degrees(angle)), rnd(math.degrees(angle))],
                   "angle_from": "+x towards +z about the handle centre",
                   "end_centres": [[rnd(end_x), 0.0, rnd(-h_R * math.sin(angle))],
                                   [rnd(end_x), 0.0, rnd(h_R * math.sin(angle))]],
                   "segments_along": 24, "segments_around": 12},
    }
    e["placement"] = ("cup axis along z, outer bottom at z = -0.05, rim at z = +0.05, handle on the "
                      "+x side in the xz-plane; not centred on its bounding box")
    e["shells"] = [
        {"name": "body", "vertices": body_vertices, "first_face": 0, "faces": body_faces,
         "volume": rnd(body_volume),
         "analytic_volume": rnd(math.pi * (ro * ro * height - ri * ri * (z1 - zb)))},
        {"name": "handle", "vertices": len(handle.vertices), "first_face": body_faces,
         "faces": len(handle.faces), "volume": rnd(handle_volume),
         "analytic_volume": rnd(math.pi * h_r * h_r * h_R * 2.0 * angle)},
    ]
    e["self_intersecting"] = True
    e["notes"] = ("Two closed, consistently oriented shells: the hollow cup (outer wall, rim, inner "
                  "wall, inner and outer bottom) and the handle. Every edge is shared by exactly "
                  "two faces in opposite directions, but the handle is not boolean-merged: its end "
                  "caps lie inside the 6 mm wall, so the handle surface passes through the outer "
                  "wall surface (self-intersection) and the two solids overlap there. Points in "
                  "the overlap have winding number 2; mesh_volume counts the overlap twice. Use "
                  "winding numbers (inside if >= 1/2), not ray parity, for inside tests.")
    e["max_vertex_deviation"] = rnd(max(
        max_vertex_distance(mesh, sdf_handle, range(body_vertices, body_vertices + len(handle.vertices) - 2)),
        revolve_vertex_deviation(mesh, profile, segments)))
    e["max_surface_deviation"] = {
        "body": rnd(ro * (1 - math.cos(math.pi / segments))),
        "handle_tube": rnd(sampled_max_abs(mesh, sdf_handle, handle_tris)),
    }
    e["surface_deviation_method"] = (
        "body: exact, against the revolved polyline profile (outer radius * (1 - cos(pi/segments))); "
        "handle_tube: sampled |torus sdf| over the tube triangles; max_vertex_deviation: body "
        "vertices against the revolved profile, handle tube vertices against the torus")
    return e


def make_bottle(filename, kind):
    segments = 48
    rb, rn, rc = 0.03, 0.012, 0.014
    z0, z_shoulder, z_neck, z_cap, z1 = -0.075, 0.015, 0.045, 0.062, 0.075
    profile = [(0.0, z0), (0.01, z0), (0.02, z0), (rb, z0)]
    profile += [(rb, z0 + (z_shoulder - z0) * k / 6) for k in range(1, 7)]
    for k in range(1, 9):  # shoulder: cosine blend from the body radius to the neck radius
        s = k / 8
        profile.append((rn + (rb - rn) * (1 + math.cos(math.pi * s)) / 2,
                        z_shoulder + (z_neck - z_shoulder) * s))
    profile += [(rn, 0.055), (rn, z_cap), (rc, z_cap), (rc, 0.0685), (rc, z1), (0.007, z1), (0.0, z1)]
    profile = [(rnd(p), rnd(z)) for p, z in profile]
    mesh = revolve(profile, segments)
    mesh.check_closed()
    # Volume of the solid of revolution of the polyline profile (Pappus per frustum).
    analytic = 0.0
    for (p0, z0_), (p1, z1_) in zip(profile, profile[1:]):
        analytic += math.pi * (z1_ - z0_) * (p0 * p0 + p0 * p1 + p1 * p1) / 3
    e = common_entry(filename, "bottle", mesh, kind)
    e["parameters"] = {"body_radius": rb, "neck_radius": rn, "cap_radius": rc,
                       "height": rnd(z1 - z0), "profile_rho_z": [list(p) for p in profile],
                       "profile_segments": segments,
                       "shoulder": "rho = neck + (body - neck) (1 + cos(pi s)) / 2, s in [0, 1]"}
    e["placement"] = ("axis along z, bottom at z = -0.075, cap top at z = +0.075 (centred on its "
                      "bounding box)")
    e["analytic_volume"] = rnd(analytic)
    e["analytic_volume_note"] = "solid of revolution of the polyline profile"
    e["max_vertex_deviation"] = rnd(revolve_vertex_deviation(mesh, profile, segments))
    e["max_surface_deviation"] = rnd(rb * (1 - math.cos(math.pi / segments)))
    e["surface_deviation_method"] = ("exact, against the revolved polyline profile: "
                                     "body radius * (1 - cos(pi/segments))")
    e["notes"] = "solid (not hollow) bottle: body, shoulder, neck and a closed cap with a ledge"
    return e


def clean_dir(directory):
    os.makedirs(directory, exist_ok=True)
    for name in sorted(os.listdir(directory)):
        if name.endswith(MESH_EXTENSIONS) or name == "manifest.json":
            os.remove(os.path.join(directory, name))


def to_json(obj, indent=0):
    """json.dumps(indent=2), except that lists of numbers (and lists of those) stay on one line."""
    pad, inner = "  " * indent, "  " * (indent + 1)
    flat = lambda x: isinstance(x, (int, float, type(None))) or (
        isinstance(x, list) and all(isinstance(y, (int, float)) for y in x))
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        items = ["%s%s: %s" % (inner, json.dumps(k), to_json(v, indent + 1)) for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, list):
        if all(flat(x) for x in obj):
            return json.dumps(obj)
        return "[\n" + ",\n".join(inner + to_json(x, indent + 1) for x in obj) + "\n" + pad + "]"
    return json.dumps(obj)


def write_json(path, obj):
    text = to_json(obj) + "\n"
    assert json.loads(text) == obj
    with open(path, "w", newline="\n") as fh:
        fh.write(text)


def make_meshes():
    clean_dir(MESH_DIR)
    entries = [
        make_box("box_04x06x10.obj", "obj", (4, 6, 10)),
        make_box("box_08x08x08.stl", "stl_bin", (8, 8, 8)),
        make_box("box_10x05x02.ply", "ply_ascii", (10, 5, 2)),
        make_cylinder("cylinder_r02_h10.off", "off", 0.02, 0.10, 40, 2, 10),
        make_cylinder("cylinder_r04_h06.ply", "ply_le", 0.04, 0.06, 64, 4, 6),
        make_sphere("sphere_r04.off", "off", 0.04, 3),
        make_sphere("sphere_r02.obj", "obj", 0.02, 3),
        make_capsule("capsule_r02_l06.ply", "ply_le", 0.02, 0.06, 32, 8, 6),
        make_capsule("capsule_r01_l08.stl", "stl_ascii", 0.01, 0.08, 24, 6, 8),
        make_torus("torus_R04_r01.ply", "ply_ascii", 0.04, 0.01, 48, 16),
        make_torus("torus_R05_r02.off", "off", 0.05, 0.02, 64, 24),
        make_mug("mug_r04_h10.obj", "obj"),
        make_bottle("bottle_r03_h15.stl", "stl_bin"),
    ]
    manifest = {
        "generator": GENERATOR,
        "units": "metres",
        "orientation": "faces counter-clockwise seen from outside (outward normals); every "
                       "edge is shared by exactly two faces in opposite directions",
        "coordinates": "float32 in every file; ascii files print the shortest decimal that "
                       "reads back to the same float32",
        "fields": {
            "vertices": "vertex count in the file (null for STL, which repeats corners; welding "
                        "identical positions gives distinct_vertices)",
            "triangles": "faces after fan triangulation ((a,b,c,d) -> (a,b,c),(a,c,d))",
            "mesh_volume": "signed volume of the mesh as written (positive: outward normals)",
            "analytic_volume": "volume of the exact shape described by parameters",
            "bbox_min/bbox_max": "of the vertices, as the shortest decimal of the float32",
            "max_vertex_deviation": "max |analytic sdf| over the vertices, read as float32 or as "
                                    "the printed decimals (rounding only: vertices are placed on "
                                    "the analytic surface)",
            "max_surface_deviation": "max |analytic sdf| over all points of the mesh surface "
                                     "(see surface_deviation_method), plus max_vertex_deviation "
                                     "as a margin for the rounding of the vertices. The distance from the "
                                     "analytic surface to the mesh is no larger (checked by "
                                     "sampling), so |sdf_mesh(q) - sdf_analytic(q)| <= this "
                                     "value for every q. For the mug it is given per part.",
        },
        "sdf_conventions": {
            "sign": "negative inside",
            "box": "q = |p| - half_extents; |max(q, 0)| + min(max(q.x, q.y, q.z), 0)",
            "sphere": "|p| - radius",
            "cylinder": "d = (hypot(x, y) - radius, |z| - height/2); |max(d, 0)| + min(max(d), 0)",
            "capsule": "|p - (0, 0, clamp(z, -L/2, L/2))| - radius",
            "torus": "hypot(hypot(x, y) - major_radius, z) - minor_radius",
        },
        "meshes": entries,
    }
    write_json(os.path.join(MESH_DIR, "manifest.json"), manifest)
    return entries


def make_formats():
    clean_dir(FORMAT_DIR)
    cube = box_mesh((0.025, 0.025, 0.025), (1, 1, 1))
    cube.check_closed()
    tri_cube = triangulate(cube)
    files = [("cube.obj", "obj", cube), ("cube.off", "off", cube),
             ("cube_ascii.ply", "ply_ascii", cube), ("cube_le.ply", "ply_le", tri_cube),
             ("cube_be.ply", "ply_be", tri_cube), ("cube_ascii.stl", "stl_ascii", tri_cube),
             ("cube_bin.stl", "stl_bin", tri_cube), ("cube.wrl", "wrl", cube)]
    listing = []
    for filename, kind, mesh in files:
        info = write_mesh(FORMAT_DIR, filename, mesh, kind)
        listing.append({"file": filename, "format": info["format"], "encoding": info["encoding"],
                        "faces": len(mesh.faces),
                        "face_type": "quads" if len(mesh.faces[0]) == 4 else "triangles",
                        "bytes": info["bytes"], "sha256": info["sha256"]})
    manifest = {
        "generator": GENERATOR,
        "units": "metres",
        "shape": "cube, side 0.05, centred at the origin, outward (counter-clockwise) faces",
        "volume": rnd(0.05 ** 3), "area": rnd(6 * 0.05 ** 2),
        "vertices": [[float(fmt(c)) for c in v] for v in cube.vertices],
        "quads": [list(f) for f in cube.faces],
        "triangles": [list(t) for t in tri_cube.faces],
        "notes": "The quad files fan-triangulate ((a,b,c,d) -> (a,b,c),(a,c,d)) to exactly "
                 "`triangles`; the triangle files list those triangles in that order (STL "
                 "repeats the corners, so its vertices must be welded). Coordinates are float32 "
                 "in the binary files and the decimal 0.025 in the ascii ones.",
        "files": listing,
    }
    write_json(os.path.join(FORMAT_DIR, "manifest.json"), manifest)
    return listing


def main():
    entries = make_meshes()
    listing = make_formats()
    for e in entries:
        print("%-22s %-4s %-20s %5d triangles %8d bytes" % (e["file"], e["format"], e["encoding"],
                                                            e["triangles"], e["bytes"]))
    for f in listing:
        print("%-22s %-4s %-20s %5d faces     %8d bytes" % (f["file"], f["format"], f["encoding"],
                                                            f["faces"], f["bytes"]))


if __name__ == "__main__":
    main()
