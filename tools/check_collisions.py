#!/usr/bin/env python3
"""Check an ACRONYM export's gripper poses for collision with python-fcl, independently of dexnet.

    check_collisions.py --acronym DIR --gripper panda|robotiq-2f85

Reads every DIR/grasps/**/*.h5 with h5py as ACRONYM's tools do (`grasps/transforms`, the 4 x 4
hand pose in the mesh frame; `grasps/qualities/flex/object_in_gripper`; `object/file`, the mesh
relative to DIR), builds the object as an fcl BVH mesh from the exported OBJ, and the hand as fcl
boxes from the makers' published dimensions (below, typed here rather than read from dexnet's
description files), with the fingers fully open. Every pose labelled object_in_gripper 1 is
tested: fcl.collide against each box; a colliding pose is "near" when the boxes shrunk by 1 mm on
every side no longer collide (the object reaches at most 1 mm into the hand), and its fcl signed
distance is reported too. Prints one JSON document:
{"poses": N, "free": n, "near": n, "far": n, "min_distance": m (over free poses, metres),
 "files": k, "worst": [{"file", "index", "distance"}...]}.

Hand frames follow ACRONYM's Franka convention: +z the approach, fingers closing along x, origin
at the hand's base (the flange / coupling face), the fingertip centre (TCP) on +z.
"""

import argparse
import json
import os
import sys

import numpy as np

# Franka Hand (Franka Emika Panda), in metres.
# - Stroke 0.08 m (datasheet: 2 x 40 mm), so the open fingers' inner faces are at x = +-0.04.
# - TCP 0.1034 m along +z (franka_description: tcp_xyz 0 0 0.1034; ACRONYM's convention).
# - Fingers from the finger joints at z = 0.0584 m (franka_description) for 0.054 m, to 0.1124 m
#   (ACRONYM's marker draws them to 0.112 m); 0.02 m thick along x and 0.02 m across.
# - Hand body: franka_ros's self-collision capsule (radius 0.04 m, 0.1 m long along y) boxed:
#   x within +-0.04, y within +-0.09, z from 0 to the finger joints.
PANDA = {
    "tcp": 0.1034,
    "boxes": [
        ((-0.04, -0.09, 0.0), (0.04, 0.09, 0.0584)),  # hand body
        ((0.04, -0.01, 0.0584), (0.06, 0.01, 0.1124)),  # +x finger, open
        ((-0.06, -0.01, 0.0584), (-0.04, 0.01, 0.1124)),  # -x finger, open
    ],
}

# Robotiq 2F-85 with the standard pads, parallel grip, frame at the coupling face.
# - Stroke 0.085 m (instruction manual): open pads' inner faces at x = +-0.0425.
# - Pads 0.022 m wide (manual), 0.038 m long, reaching 0.163 m from the coupling when open
#   (manual's outline drawing), 0.013 m thick: z 0.125 to 0.163; TCP at the pad centre, 0.15 m
#   (approximate: the fingers rise a little as they close).
# - Housing 0.143 m wide along x, 0.075 m deep (y within +-0.0375), 0.075 m high; the outer
#   knuckle linkages from z = 0.075 to the pads, 0.017 m wide in x at x = +-(0.0555..0.0725),
#   0.027 m across in y (outline drawing, approximate).
ROBOTIQ = {
    "tcp": 0.15,
    "boxes": [
        ((-0.0715, -0.0375, 0.0), (0.0715, 0.0375, 0.075)),  # housing
        ((-0.0725, -0.0135, 0.075), (-0.0555, 0.0135, 0.125)),  # -x linkage
        ((0.0555, -0.0135, 0.075), (0.0725, 0.0135, 0.125)),  # +x linkage
        ((0.0425, -0.011, 0.125), (0.0555, 0.011, 0.163)),  # +x pad, open
        ((-0.0555, -0.011, 0.125), (-0.0425, 0.011, 0.163)),  # -x pad, open
    ],
}

HANDS = {"panda": PANDA, "robotiq-2f85": ROBOTIQ}
NEAR = 0.001


def load_obj(path):
    vertices, faces = [], []
    with open(path) as f:
        for line in f:
            p = line.split()
            if p and p[0] == "v":
                vertices.append([float(x) for x in p[1:4]])
            elif p and p[0] == "f":
                idx = [int(x.split("/")[0]) for x in p[1:]]
                idx = [i - 1 if i > 0 else len(vertices) + i for i in idx]
                for k in range(1, len(idx) - 1):
                    faces.append([idx[0], idx[k], idx[k + 1]])
    return np.array(vertices, dtype=np.float64), np.array(faces, dtype=np.int64)


def mesh_object(fcl, path):
    v, f = load_obj(path)
    m = fcl.BVHModel()
    m.beginModel(len(v), len(f))
    m.addSubModel(v, f)
    m.endModel()
    return fcl.CollisionObject(m, fcl.Transform())


def box_objects(fcl, hand, pose, shrink=0.0):
    """The hand's boxes placed by the 4 x 4 `pose` (hand frame to mesh frame)."""
    r, t = pose[:3, :3], pose[:3, 3]
    out = []
    for lo, hi in hand["boxes"]:
        lo, hi = np.array(lo), np.array(hi)
        size = hi - lo - 2.0 * shrink
        if np.any(size <= 0):
            continue
        centre = r @ ((lo + hi) / 2.0) + t
        out.append(fcl.CollisionObject(fcl.Box(*size), fcl.Transform(r, centre)))
    return out


def collides(fcl, a, boxes):
    return any(fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0 for b in boxes)


def distance(fcl, a, boxes):
    req = fcl.DistanceRequest(enable_signed_distance=True)
    return min(fcl.distance(a, b, req, fcl.DistanceResult()) for b in boxes)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--acronym", required=True)
    ap.add_argument("--gripper", required=True, choices=sorted(HANDS))
    args = ap.parse_args()
    import fcl
    import h5py

    hand = HANDS[args.gripper]
    report = {"poses": 0, "free": 0, "near": 0, "far": 0, "min_distance": None, "files": 0, "worst": [],
              "gripper_types": []}
    root = args.acronym
    for dirpath, _, files in sorted(os.walk(os.path.join(root, "grasps"))):
        for name in sorted(files):
            if not name.endswith(".h5"):
                continue
            path = os.path.join(dirpath, name)
            with h5py.File(path, "r") as f:
                poses = np.asarray(f["grasps/transforms"][()])
                label = np.asarray(f["grasps/qualities/flex/object_in_gripper"][()])
                mesh_file = f["object/file"][()].decode("utf-8")
                scale = float(f["object/scale"][()])
                kind = f["gripper/type"][()].decode("utf-8")
            if kind not in report["gripper_types"]:
                report["gripper_types"].append(kind)
            if scale != 1.0:
                sys.exit(f"{path}: object/scale {scale}, expected 1")
            report["files"] += 1
            obj = mesh_object(fcl, os.path.join(root, mesh_file))
            rel = os.path.relpath(path, root)
            for i in np.flatnonzero(label == 1):
                pose = poses[i]
                report["poses"] += 1
                boxes = box_objects(fcl, hand, pose)
                if not collides(fcl, obj, boxes):
                    report["free"] += 1
                    d = distance(fcl, obj, boxes)
                    m = report["min_distance"]
                    report["min_distance"] = d if m is None else min(m, d)
                    continue
                d = distance(fcl, obj, boxes)
                near = not collides(fcl, obj, box_objects(fcl, hand, pose, shrink=NEAR))
                report["near" if near else "far"] += 1
                report["worst"].append({"file": rel, "index": int(i), "distance": d, "near": near})
    json.dump(report, sys.stdout)
    print()


if __name__ == "__main__":
    main()
