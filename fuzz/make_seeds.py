#!/usr/bin/env python3
"""Writes the seed corpus of every fuzz target under fuzz/corpus/<target>/.

Seeds come from the project's own fixtures (fixtures/formats, fixtures/records) and a few small
meshes written here that reach the parsers' rarer branches. The `database` target also gets
a small redb file (one object, built and released) made with a dexnet binary (pass its path; without one they are skipped).
Run from the repository root: `python3 fuzz/make_seeds.py [target/release/dexnet]`.
"""
import math
import os
import shutil
import struct
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORPUS = os.path.join(ROOT, "fuzz", "corpus")


def tetra():
    v = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
    f = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    return v, f


def sphere(n=6):
    """A small UV sphere: a closed mesh with curved, unequal triangles."""
    v = [(0.0, 0.0, 1.0)]
    for i in range(1, n):
        th = math.pi * i / n
        for j in range(n):
            ph = 2 * math.pi * j / n
            v.append((math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)))
    v.append((0.0, 0.0, -1.0))
    f = []
    for j in range(n):
        f.append((0, 1 + j, 1 + (j + 1) % n))
    for i in range(n - 2):
        for j in range(n):
            a, b = 1 + i * n + j, 1 + i * n + (j + 1) % n
            f += [(a, a + n, b), (b, a + n, b + n)]
    last = len(v) - 1
    for j in range(n):
        a, b = 1 + (n - 2) * n + j, 1 + (n - 2) * n + (j + 1) % n
        f.append((a, last, b))
    return v, f


def obj_seeds():
    v, f = tetra()
    yield "tetra_neg_slash.obj", (
        "mtllib x.mtl\no t\ng g1\n"
        + "".join(f"v {x} {y} {z} 1.0 0.5 0.5\n" for x, y, z in v)
        + "vt 0 0\nvn 0 0 1\nusemtl m\ns off\n"
        + "f -4/1/1 -2/1/1 -3/1/1\nf 1//1 2//1 4//1\nf 1/1 4/1 3/1\nf 2 3 \\\n 4\nl 1 2\np 3\n"
    ).encode()
    yield "faces_first_crlf.obj", (
        "f 1 2 3 4\r\n" + "".join(f"v {x:e} {y:e} {z:e}\r\n" for x, y, z in [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)])
    ).encode()
    sv, sf = sphere(5)
    yield "sphere.obj", ("".join(f"v {x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in sv) + "".join(f"f {a+1} {b+1} {c+1}\n" for a, b, c in sf)).encode()


def off_seeds():
    v, f = tetra()
    yield "tetra_coff_comments.off", (
        "# comment\nCOFF\n4 4 6 # counts\n"
        + "".join(f"{x} {y} {z} 255 0 0 255\n" for x, y, z in v)
        + "".join(f"3 {a} {b} {c} 1 0 0\n" for a, b, c in f)
    ).encode()
    yield "quad_glued.off", b"OFF4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n"
    yield "tri_noff.off", b"NOFF\n3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n"
    yield "tri_stoff.off", b"STOFF\n3 1 0\n0 0 0 0 0\n1 0 0 1 0\n0 1 0 0 1\n3 0 1 2\n"


def ply_binary(big, v, f, vtype="f", itype="i", ltype="B"):
    names = {"f": "float", "d": "double", "i": "int", "I": "uint", "B": "uchar", "h": "short", "H": "ushort"}
    order = "big" if big else "little"
    head = (
        f"ply\nformat binary_{order}_endian 1.0\nelement vertex {len(v)}\n"
        f"property {names[vtype]} x\nproperty {names[vtype]} y\nproperty {names[vtype]} z\n"
        f"element face {len(f)}\nproperty list {names[ltype]} {names[itype]} vertex_indices\nend_header\n"
    ).encode()
    e = ">" if big else "<"
    body = b"".join(struct.pack(e + vtype * 3, *p) for p in v)
    body += b"".join(struct.pack(e + ltype + itype * len(t), len(t), *t) for t in f)
    return head + body


def ply_seeds():
    v, f = tetra()
    yield "tetra_le_double_uint.ply", ply_binary(False, v, f, "d", "I", "B")
    yield "tetra_be_short.ply", ply_binary(True, v, f, "f", "h", "H")
    yield "tetra_ascii_extra.ply", (
        "ply\nformat ascii 1.0\nobj_info x\nelement vertex 4\nproperty float x\nproperty float y\n"
        "property float z\nproperty uchar red\nelement material 1\nproperty float k\n"
        "element face 4\nproperty list uchar int vertex_indices\nproperty list uchar float texcoord\n"
        "end_header\n"
        + "".join(f"{x} {y} {z} 7\n" for x, y, z in v)
        + "0.5\n"
        + "".join(f"3 {a} {b} {c} 2 0.1 0.2\n" for a, b, c in f)
    ).encode()


def stl_binary(header, tris):
    out = header.ljust(80, b" ")[:80] + struct.pack("<I", len(tris))
    for t in tris:
        out += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *p) for p in t) + b"\0\0"
    return out


def stl_seeds():
    v, f = tetra()
    tris = [[v[i] for i in t] for t in f]
    yield "tetra_solid_header.stl", stl_binary(b"solid but binary", tris)
    ascii_ = "solid t\n"
    for t in tris:
        ascii_ += "facet normal 0 0 0\n outer loop\n" + "".join(f"  vertex {x} {y} {z}\n" for x, y, z in t) + " endloop\nendfacet\n"
    yield "tetra_ascii.stl", (ascii_ + "endsolid t\n").replace("facet normal", "FACET NORMAL", 1).encode()


def wrl_seeds():
    """VRML 2.0 files like the parser's own test fixtures (src/mesh/import/wrl.rs)."""
    v, f = tetra()
    points = ", ".join(f"{x} {y} {z}" for x, y, z in v)
    index = " ".join(f"{a} {b} {c} -1" for a, b, c in f)
    shape = f"Shape {{ geometry IndexedFaceSet {{ coord Coordinate {{ point [ {points} ] }} coordIndex [ {index} ] }} }}"
    yield "tetra_kicad_layout.wrl", (
        "#VRML V2.0 utf8\r\n#kicad StepUp wrl exported\r\n"
        "Shape {\r\n\tappearance Appearance {material DEF PIN-01 Material {\r\n"
        "\t\tdiffuseColor 0.824 0.820 0.781\r\n\t\t}\r\n\t}\r\n}\r\n"
        "Shape { geometry IndexedFaceSet \r\n{ creaseAngle 0.50 coordIndex ["
        + ",".join(f"{a},{b},{c},-1" for a, b, c in f)
        + "]\r\ncoord Coordinate { point ["
        + ",".join(f"{x} {y} {z}" for x, y, z in v)
        + "]\r\n}}\r\nappearance Appearance{material USE PIN-01 }\r\n}\r\n"
    ).encode()
    yield "def_use_transforms.wrl", (
        "#VRML V2.0 utf8\n"
        f"Transform {{ translation -5 0 0 children DEF C {shape} }}\n"
        "Transform { children [ USE C ] scale 1.5 -0.5 2 center 0.2 -0.4 0.7 "
        "scaleOrientation 0 1 1 0.6 translation 1 2 3 rotation -1 0.5 0.25 2.1 }\n"
        "DEF T Transform { translation 0 0 3 children [ USE C ] }\n"
        "Transform { scale 2 2 2 children USE T }\n"
        + shape.replace("coordIndex", "ccw FALSE coordIndex") + "\n"
    ).encode()
    yield "skipped_nodes.wrl", (
        "#VRML V2.0 utf8\n"
        "PROTO Thing [ field SFNode n Shape { geometry Box { } } field SFString s \"}]\\\" [\" ] "
        "{ Group { children IS kids } }\n"
        "EXTERNPROTO Ext [ field SFInt32 a ] [ \"urn:x\" ]\n"
        "WorldInfo { title \"a \\\"quoted\\\" } title\" info [ \"[\", \"{\" ] }\n"
        "DEF Clock TimeSensor { loop TRUE }\n"
        "ROUTE Clock.fraction_changed TO Turn.set_fraction\n"
        "Script { url \"javascript: function f() { return ']'; }\" field SFFloat x 0.5 }\n"
        "Shape { geometry IndexedLineSet { coord DEF P Coordinate { point [ " + points + " ] } "
        "coordIndex [ 0 1 -1 ] } }\n"
        "Shape { appearance Appearance { material Material { } } geometry Sphere { radius 2 } }\n"
        f"Switch {{ choice [ {shape} Shape {{ geometry IndexedFaceSet {{ coord USE P coordIndex [ {index} ] }} }} ] whichChoice 1 }}\n"
        f"LOD {{ range [ 10 ] level [ {shape} {shape} ] }}\n"
        f"Collision {{ proxy {shape} children [ Billboard {{ children Anchor {{ url \"x\" children {shape} }} }} ] }}\n"
    ).encode()


def fixture_meshes(ext):
    d = os.path.join(ROOT, "fixtures", "formats")
    for name in sorted(os.listdir(d)):
        if name.endswith("." + ext):
            with open(os.path.join(d, name), "rb") as fh:
                yield "fixture_" + name, fh.read()


def write(target, name, data):
    d = os.path.join(CORPUS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as fh:
        fh.write(data)


def entry(table, key, value):
    key = key.encode() if isinstance(key, str) else key
    return bytes([table, len(key)]) + key + struct.pack("<H", len(value)) + value


def main():
    dexnet = sys.argv[1] if len(sys.argv) > 1 else None
    shutil.rmtree(CORPUS, ignore_errors=True)
    gens = {"obj": obj_seeds, "off": off_seeds, "ply": ply_seeds, "stl": stl_seeds, "wrl": wrl_seeds}
    # The preprocess target's first byte: bits 0-1 pick obj, off, ply or stl, bit 3 wrl.
    for sel, ext in [(0, "obj"), (1, "off"), (2, "ply"), (3, "stl"), (8, "wrl")]:
        for name, data in list(fixture_meshes(ext)) + list(gens[ext]()):
            write("parse_" + ext, name, data)
            write("preprocess", name, bytes([sel]) + data)
            write("preprocess", "scanned_" + name, bytes([sel | 4]) + data)
    recs = {}
    for kind, name in enumerate(["object", "mesh", "sdf", "grasps"]):
        with open(os.path.join(ROOT, "fixtures", "records", "v1", name + ".bin"), "rb") as fh:
            recs[name] = fh.read()
        write("records", name + ".bin", bytes([kind]) + recs[name])
    key = "psb/1298"
    write("database", "entries_object_mesh.bin", entry(1, key, recs["object"]) + entry(2, key, recs["mesh"]))
    write("database", "entries_all.bin", b"".join(entry(t, key, recs[n]) for t, n in [(1, "object"), (2, "mesh"), (3, "sdf"), (4, "grasps")]))
    write("database", "entries_meta.bin", entry(0, "schema_version", struct.pack("<I", 1)) + entry(1, key, recs["object"]))
    if dexnet:
        with tempfile.TemporaryDirectory() as tmp:
            cube = os.path.join(ROOT, "fixtures", "formats", "cube.obj")
            db = os.path.join(tmp, "d.redb")
            run = lambda *a: subprocess.run([dexnet, "--db", db, *a], check=True, capture_output=True)
            run("init")
            run("import", cube)
            run("build", "--sdf-dim", "12", "--sdf-padding", "2", "--grasps", "3", "--samples", "5", "-j", "1")
            run("release", "create", "r1")
            shutil.copy(db, os.path.join(CORPUS, "database", "built_released_db"))


if __name__ == "__main__":
    main()
