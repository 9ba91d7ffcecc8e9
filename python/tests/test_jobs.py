"""`similar` and `plan` give the command line's documents (`--json`)."""

from __future__ import annotations

import pytest

import dexnet


def test_similar_matches_the_command_line(built):
    db = dexnet.open(built.db)
    for key in db.keys():
        cli = built.json("similar", key, "-k", "5")
        py = db.similar(key, k=5)
        assert py["query"] == cli["query"] == key
        assert [n["key"] for n in py["neighbors"]] == [n["key"] for n in cli["neighbors"]]
        assert key not in [n["key"] for n in py["neighbors"]]
        for a, b in zip(py["neighbors"], cli["neighbors"]):
            assert a["category"] == b["category"]
            assert a["distance"] == pytest.approx(b["distance"], rel=1e-6, abs=1e-7)


def test_plan_matches_the_command_line(built):
    db = dexnet.open(built.db)
    key = db.keys()[0]
    for policy in ("dexnet", "thompson", "uniform"):
        cli = built.json("plan", key, "--policy", policy, "--iterations", "200", "--seed", "3")
        py = db.plan(key, policy=policy, iterations=200, seed=3)
        assert py.pop("seconds") >= 0 and cli.pop("seconds") >= 0
        assert py == cli, policy
    everything = db.plan(key, policy="uniform", iterations=50, top=None)
    assert len(everything["grasps"]) == everything["candidates"]


def test_plan_and_similar_refuse_bad_arguments(built):
    db = dexnet.open(built.db)
    key = db.keys()[0]
    with pytest.raises(ValueError, match="unknown policy"):
        db.plan(key, policy="greedy")
    with pytest.raises(ValueError, match="iterations"):
        db.plan(key, iterations=0)
    with pytest.raises(ValueError, match="-k"):
        db.similar(key, k=0)
    with pytest.raises(OverflowError):
        db.similar(key, k=-1)
    with pytest.raises(TypeError):
        db.similar(3)
    with pytest.raises(dexnet.NoObjectError):
        db.plan("no/such", iterations=10)


def test_onnxruntime_comes_from_the_installed_wheel(built, tmp_path):
    """`similar` on a mesh file needs ONNX Runtime: the package hands the Rust side the library
    of the `onnxruntime` wheel it depends on, from any folder, without ORT_DYLIB_PATH."""
    import json
    import os
    import subprocess
    import sys

    from pathlib import Path

    mesh = Path(__file__).resolve().parents[2] / "fixtures" / "meshes" / "sphere_r02.obj"
    script = (
        "import json, os, dexnet, onnxruntime\n"
        "p = dexnet._native.onnxruntime_path()\n"
        "db = dexnet.open(%r)\n"
        "r = db.similar(%r, k=2)\n"
        "print(json.dumps({'lib': p, 'pkg': os.path.dirname(onnxruntime.__file__), 'n': len(r['neighbors'])}))\n"
    ) % (str(built.db), str(mesh))
    env = {k: v for k, v in os.environ.items() if k != "ORT_DYLIB_PATH"}
    out = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["lib"].startswith(doc["pkg"]), doc
    assert doc["n"] == 2
