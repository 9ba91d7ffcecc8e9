#!/usr/bin/env python3
"""Retrieval quality through the database (issue 5, item 6), end to end: import the PSB models
the shipped CNN never trained on (the held-out half of tools/train_embedding.py's split), build
their embeddings and index with `dexnet build`, then ask `dexnet similar KEY -k 1 --json` for every
object and count how often the nearest neighbour has the same class (leave-one-out 1-NN).

    python3 tools/eval_similar.py [--meshes ../shared/meshes] [--fold 0] [--bin target/release/dexnet]

tools/eval_retrieval.rs computes the same figure in-process, next to the D2 baseline in the
same run; this script proves the stored index answers it.
"""
import argparse, importlib.util, json, os, subprocess, sys, tempfile, time

here = os.path.dirname(os.path.abspath(__file__))
spec = importlib.util.spec_from_file_location("train_embedding", os.path.join(here, "train_embedding.py"))
te = importlib.util.module_from_spec(spec)
spec.loader.exec_module(te)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--meshes", default=os.path.join(here, "../../shared/meshes"))
    ap.add_argument("--fold", type=int, default=0, choices=[0, 1])
    ap.add_argument("--bin", default=os.path.join(here, "../target/release/dexnet"))
    args = ap.parse_args()
    psb = os.path.join(args.meshes, "psb")
    models = te.read_cla(os.path.join(psb, "classification.cla"))
    _, held_out = te.split(models, args.fold)
    with tempfile.TemporaryDirectory() as tmp:
        db = os.path.join(tmp, "psb.redb")
        run = lambda *a: subprocess.run([args.bin, "--db", db, *a], check=True, capture_output=True, text=True)
        run("init")
        by_class = {}
        for mid, c in held_out:
            by_class.setdefault(c, []).append(os.path.join(psb, "models", f"PSB_{mid}.off"))
        for c, files in sorted(by_class.items()):
            run("import", "--layout", "flat", "--category", c, *files)
        t0 = time.time()
        run("build", "--stages", "embedding,index", "--json")
        build_s = time.time() - t0
        objects = json.loads(run("ls", "--json").stdout)["objects"]
        category = {o["key"]: o["category"] for o in objects}
        hits, lat = 0, []
        for key in sorted(category):
            t = time.time()
            doc = json.loads(run("similar", key, "-k", "1", "--json").stdout)
            lat.append(time.time() - t)
            hits += doc["neighbors"][0]["category"] == category[key]
        n = len(category)
        lat.sort()
        print(f"held-out PSB fold {args.fold}: {n} objects in {len(by_class)} classes")
        print(f"1-NN accuracy through `dexnet similar`: {hits}/{n} = {100 * hits / n:.1f}%")
        print(f"embedding + index build: {build_s:.1f} s ({1000 * build_s / n:.1f} ms/object, all cores)")
        print(f"`dexnet similar` process latency, median: {1000 * lat[len(lat) // 2]:.1f} ms")


if __name__ == "__main__":
    sys.exit(main())
