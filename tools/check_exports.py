#!/usr/bin/env python3
"""Open dexnet exports with the readers their users use and print one JSON document of what
they read. The tests run it to compare the readers' view with the values dexnet exported.

    check_exports.py [--bits] [--csv FILE] [--npz FILE] [--h5 FILE]
                     [--graspnet DIR] [--acronym DIR] [--mesh DIR]     (each option repeatable)

Readers: pandas.read_csv (csv), numpy.load (npz, graspnet .npy), h5py (h5, acronym; following
ACRONYM's load_grasps / load_mesh), trimesh (mesh and the acronym mesh; a plain OBJ parser when
trimesh is not installed, reported as "reader": "builtin").

Output: {"csv": {FILE: ...}, "npz": {FILE: ...}, "h5": {FILE: ...}, "graspnet": {DIR: ...},
"acronym": {DIR: {RELPATH: ...}}, "mesh": {DIR: {RELPATH: ...}}}, only for the options given.
An array is {"dtype": numpy dtype name (or dtype.str for text, e.g. "<U10"), "shape": [...],
"data": flat C-order list}. Floats are JSON numbers with NaN as null; with --bits every float
is instead its IEEE-754 binary64 bit pattern as an unsigned integer (float32 values widened),
so a reader on the other side can compare exactly. Exit status 1 with a message on stderr when
a file cannot be read.
"""

import argparse
import json
import math
import os
import sys

import numpy as np

BITS = False
# ACRONYM's panda gripper: fingertip centre along +z of the gripper frame (Franka hand TCP).
PANDA_TCP_OFFSET = 0.1034


def flt(x):
    x = float(x)
    if BITS:
        return int(np.array(x, dtype="<f8").view("<u8"))
    return None if math.isnan(x) else x


def array(a):
    a = np.asarray(a)
    kind = a.dtype.kind
    if kind == "f":
        if BITS:
            data = a.astype("<f8").ravel().view("<u8").tolist()
        else:
            data = [None if math.isnan(v) else v for v in a.astype("<f8").ravel().tolist()]
        dtype = a.dtype.name
    elif kind in "iub":
        data = a.ravel().tolist()
        dtype = a.dtype.name
    elif kind == "U":
        data = a.ravel().tolist()
        dtype = a.dtype.str
    elif kind == "S":
        data = [v.decode("utf-8") for v in a.ravel().tolist()]
        dtype = a.dtype.str
    else:
        raise ValueError(f"unexpected dtype {a.dtype}")
    if a.ndim == 0:
        data = data[0]
    return {"dtype": dtype, "shape": list(a.shape), "data": data}


def cell(v, kind):
    """One table value: kind is the column's numpy dtype kind."""
    import pandas as pd

    if kind == "f":
        return flt(v)
    if kind in "iu":
        return int(v)
    if kind == "b":
        return bool(v)
    return None if pd.isna(v) else str(v)


def rows_of(df):
    kinds = {c: df[c].dtype.kind for c in df.columns}
    return [{k: cell(v, kinds[k]) for k, v in rec.items()} for rec in df.to_dict(orient="records")]


def read_csv(path):
    import pandas as pd

    plain = pd.read_csv(path)
    # pandas 3's default parser round-trips (and deprecates the option); older pandas needs
    # float_precision="round_trip" to be guaranteed exact.
    if int(pd.__version__.split(".")[0]) < 3:
        exact = pd.read_csv(path, float_precision="round_trip")
    else:
        exact = plain
    return {
        "pandas": pd.__version__,
        "columns": list(plain.columns),
        "dtypes": {c: str(plain[c].dtype) for c in plain.columns},
        "rows": rows_of(plain),
        "rows_round_trip": rows_of(exact),
    }


def read_npz(path):
    with np.load(path, allow_pickle=False) as z:
        return {name: array(z[name]) for name in z.files}


def read_h5(path):
    import h5py

    out = {}
    with h5py.File(path, "r") as f:

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = array(obj[()])

        f.visititems(visit)
    return out


def rotation_checks(r):
    r = np.asarray(r, dtype=np.float64)
    return {
        "det": flt(np.linalg.det(r)),
        "orthonormal_error": flt(np.abs(r.T @ r - np.eye(3)).max()),
    }


def read_graspnet(root):
    import pandas as pd

    index = pd.read_csv(os.path.join(root, "index.csv"), keep_default_na=False, dtype={"key": str, "file": str})
    arrays = {}
    for rec in index.to_dict(orient="records"):
        a = np.load(os.path.join(root, rec["file"]), allow_pickle=False)
        entry = array(a)
        grasps = []
        # graspnetAPI's Grasp accessors: score, width, height, depth = row[0:4],
        # rotation_matrix = row[4:13].reshape(3, 3), translation = row[13:16], object_id = row[16].
        for row in a.reshape(-1, 17):
            r = row[4:13].reshape(3, 3)
            g = rotation_checks(r)
            g["approach"] = [flt(v) for v in r[:, 0]]
            g["closing"] = [flt(v) for v in r[:, 1]]
            g["translation"] = [flt(v) for v in row[13:16]]
            g["object_id"] = int(row[16])
            grasps.append(g)
        entry["grasps"] = grasps
        arrays[rec["file"]] = entry
    return {
        "index": rows_of(index),
        "arrays": arrays,
    }


def load_obj(path, process):
    try:
        import trimesh
    except ImportError:
        trimesh = None
    if trimesh is not None:
        m = trimesh.load(path, process=process)
        if isinstance(m, trimesh.Scene):
            m = m.to_geometry() if hasattr(m, "to_geometry") else m.dump(concatenate=True)
        return {
            "reader": "trimesh",
            "vertices": np.asarray(m.vertices),
            "faces": np.asarray(m.faces),
            "is_watertight": bool(m.is_watertight),
            "center_mass": np.asarray(m.center_mass) if m.is_watertight else None,
        }
    vertices, faces = [], []
    with open(path) as f:
        for line in f:
            p = line.split()
            if p and p[0] == "v":
                vertices.append([float(x) for x in p[1:4]])
            elif p and p[0] == "f":
                faces.append([int(x.split("/")[0]) - 1 for x in p[1:4]])
    return {
        "reader": "builtin",
        "vertices": np.array(vertices, dtype=np.float64).reshape(-1, 3),
        "faces": np.array(faces, dtype=np.int64).reshape(-1, 3),
        "is_watertight": None,
        "center_mass": None,
    }


def read_meshes(root):
    out = {}
    for dirpath, _, files in sorted(os.walk(root)):
        for name in sorted(files):
            if not name.endswith(".obj"):
                continue
            path = os.path.join(dirpath, name)
            rel = os.path.relpath(path, root).replace(os.sep, "/")
            m = load_obj(path, process=False)
            with open(path, encoding="utf-8") as f:
                comments = [line.rstrip("\n") for line in f if line.startswith("#")]
            out[rel] = {
                "reader": m["reader"],
                "comments": comments,
                "vertices": array(m["vertices"])["data"],
                "faces": m["faces"].astype(np.int64).ravel().tolist(),
                "is_watertight": m["is_watertight"],
            }
    return out


def text(ds):
    v = ds[()]
    return v.decode("utf-8") if isinstance(v, bytes) else str(v)


def read_acronym(root):
    import h5py

    out = {}
    grasps_dir = os.path.join(root, "grasps")
    for dirpath, _, files in sorted(os.walk(grasps_dir)):
        for name in sorted(files):
            if not name.endswith(".h5"):
                continue
            path = os.path.join(dirpath, name)
            rel = os.path.relpath(path, root).replace(os.sep, "/")
            # ACRONYM's load_grasps.
            data = h5py.File(path, "r")
            T = np.array(data["grasps/transforms"])
            success = np.array(data["grasps/qualities/flex/object_in_gripper"])
            # ACRONYM's load_mesh: object/file relative to mesh_root, scaled by object/scale.
            # h5py returns the string as bytes, as it does for ACRONYM's own files.
            mesh_fname = data["object/file"][()]
            mesh_scale = data["object/scale"][()]
            if isinstance(mesh_fname, bytes):
                mesh_fname = mesh_fname.decode("utf-8")
            m = load_obj(os.path.join(root, mesh_fname), process=True)
            vertices = m["vertices"] * mesh_scale
            grasps = []
            for t in T.reshape(-1, 4, 4):
                g = rotation_checks(t[:3, :3])
                g["closing"] = [flt(v) for v in t[:3, 0]]
                g["approach"] = [flt(v) for v in t[:3, 2]]
                g["fingertip_center"] = [flt(v) for v in (t @ np.array([0.0, 0.0, PANDA_TCP_OFFSET, 1.0]))[:3]]
                g["bottom_row"] = [flt(v) for v in t[3]]
                grasps.append(g)
            out[rel] = {
                "object_file": mesh_fname,
                "object_scale": flt(mesh_scale),
                "object_com": [flt(v) for v in np.array(data["object/com"])],
                "gripper_type": text(data["gripper/type"]),
                "gripper_configuration": [flt(v) for v in np.ravel(np.array(data["gripper/configuration"]))],
                "key": text(data["object/dexnet/key"]),
                "transforms_shape": list(T.shape),
                "transforms_dtype": T.dtype.name,
                "success": success.astype(np.int64).tolist(),
                "success_dtype": success.dtype.name,
                "pf": array(np.array(data["grasps/qualities/dexnet/pf"]))["data"],
                "grasps": grasps,
                "mesh_reader": m["reader"],
                "mesh_vertices": int(len(vertices)),
                "mesh_faces": int(len(m["faces"])),
                "mesh_bounds": [flt(v) for v in np.concatenate([vertices.min(0), vertices.max(0)])] if len(vertices) else [],
                "mesh_center_mass": None if m["center_mass"] is None else [flt(v) for v in m["center_mass"] * mesh_scale],
                "datasets": read_h5(path),
            }
            data.close()
    return out


def main():
    global BITS
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--bits", action="store_true", help="floats as their IEEE-754 bit patterns")
    for opt in ["csv", "npz", "h5", "graspnet", "acronym", "mesh"]:
        p.add_argument(f"--{opt}", action="append", default=[], metavar="PATH")
    args = p.parse_args()
    BITS = args.bits
    readers = {
        "csv": read_csv,
        "npz": read_npz,
        "h5": read_h5,
        "graspnet": read_graspnet,
        "acronym": read_acronym,
        "mesh": read_meshes,
    }
    doc = {}
    for opt, reader in readers.items():
        for path in getattr(args, opt):
            try:
                doc.setdefault(opt, {})[path] = reader(path)
            except Exception as e:  # report which file failed, as one line
                print(f"check_exports.py: cannot read {path} as {opt}: {type(e).__name__}: {e}", file=sys.stderr)
                return 1
    json.dump(doc, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
