#!/usr/bin/env python3
"""Trains the view CNN of the shape embedding (DESIGN 2.6) and exports it to ONNX.

The views come from dexnet itself: this script writes a mesh list and runs the `embed_views`
example (tools/embed_views.rs), which canonicalises each mesh and renders its 50 depth views
exactly as `dexnet` does, into a .npy file (cached under `.cache-train/`, keyed by the list and
the rendering options). A small CNN maps one view (32x32 by default, `--size S` for S x S: dexnet
renders at whatever size the model's input asks for) to a 128-d non-negative feature vector;
during training the features of an object's views are max-pooled (as the embedding does) and a
linear layer classifies the category, beside an optional supervised-contrastive term on the
normalised pooled features. Only the per-view CNN is exported: input `views` float32
[batch, 1, S, S], output `features` float32 [batch, 128], batch dynamic.

Data (issue 17, item 5): the categorised meshes of ../shared/corpus (sources `infomr`,
`labeled_psb`, `shapenet_subset` and `gibson`, every category with at least 2 members; the
one-per-category `ycb` and `ocrtoc` scans are left out, since a class of one gives neither the
classifier nor the contrastive term anything to learn), plus the training half of the labelled
Princeton Shape Benchmark models in ../shared/meshes/psb (fold 0: the even ranks of each class
by FNV-1a-64 of `psb/<id>`). The other 85 PSB models are the held-out benchmark of
tools/eval_retrieval.rs: they are never rendered, trained on or looked at here. Categories are
the folder names lower-cased, so `Cup` of infomr, labeled_psb and PSB are one class.

- `--cv-fold F` (of `--cv-folds K`, default 3) leaves out the models of fold F of the corpus's
  PSB-derived sources (`infomr`, `labeled_psb`): per class, members sorted by
  FNV-1a-64 of `corpus/<file>`, rank mod K == F. tools/eval_retrieval.rs `--corpus` answers each
  query of fold F with the model trained without it.
- `--val` is the model-selection mode: it trains on the corpus alone and reports leave-one-out
  1-NN retrieval (PCA to 100 dimensions, as dexnet does) on the 92 PSB training models, which it
  then never trained on. Hyperparameters were chosen on this figure only.

Seeded: numpy and torch seeds are fixed and torch runs with deterministic algorithms, and the
views are a function of the meshes, so a rerun with the same versions and thread count should
give the same weights (TRAIN_THREADS, default 1, sets the thread count).

Usage (from the repository root, with torch, onnx and onnxruntime installed; see
fixtures/models/README.md for the figures of each shipped model):

    python3 tools/train_embedding.py [--val | --cv-fold F] [--epochs 20] [--out FILE.onnx]

The shipped `dexnet-mvcnn32-v2` is `TRAIN_THREADS=1 python3 tools/train_embedding.py --out
fixtures/models/dexnet-mvcnn32-v2.onnx` (every option at its default); its fold models for
tools/eval_retrieval.rs `--corpus` add `--cv-fold F` for F = 0, 1, 2. v1 came from this script as
it was before issue 17 (`git show 3fba9c0:tools/train_embedding.py`).
"""

import argparse
import csv
import hashlib
import os
import subprocess
import sys
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VIEWS = 50
SIZE = 32
FEATURES = 128
CORPUS_SOURCES = ("infomr", "labeled_psb", "shapenet_subset", "gibson")
# PSB training-half models whose views are pixel for pixel those of a held-out model (the
# benchmark repeats a few models under two ids: 697 = 714, 715 = 696, 10341 = 10342). Training
# on them would be training on the held-out model, so they are left out. No corpus mesh comes
# that close to a held-out model (the nearest is 0.034 in mean pixel distance, against 0.112 for
# the median nearest neighbour); the corpus's own deduplication removed exact copies.
PSB_DUPLICATES_OF_HELD_OUT = {"697", "715", "10341"}
PSB_DERIVED = ("infomr", "labeled_psb")


def fnv1a64(text):
    """FNV-1a, 64 bit, of the UTF-8 bytes; tools/eval_retrieval.rs uses the same function."""
    h = 0xCBF29CE484222325
    for b in text.encode("utf-8"):
        h ^= b
        h = (h * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def read_cla(path):
    """(model id, class name) pairs of a PSB .cla file, in file order."""
    tokens = open(path).read().split("\n")
    out = []
    i = 2
    while i < len(tokens):
        line = tokens[i].split()
        i += 1
        if len(line) == 3 and not line[0].isdigit():
            name, n = line[0], int(line[2])
            taken = 0
            while taken < n:
                t = tokens[i].strip()
                i += 1
                if t:
                    out.append((t, name))
                    taken += 1
    return out


def psb_split(models, fold):
    """Per class, models sorted by fnv1a64("psb/<id>"); even ranks train and odd ranks evaluate
    in fold 0, the other way round in fold 1. Returns (train, evaluate) lists of (id, class)."""
    by_class = {}
    for mid, c in models:
        by_class.setdefault(c, []).append(mid)
    train, evaluate = [], []
    for c in sorted(by_class):
        ranked = sorted(by_class[c], key=lambda m: fnv1a64("psb/" + m))
        for r, m in enumerate(ranked):
            (train if (r % 2 == fold) else evaluate).append((m, c))
    return train, evaluate


def class_folds(items, k):
    """Fold of each item (dicts with `key` and `label`): per label, members sorted by
    fnv1a64(key), rank mod k. tools/eval_retrieval.rs computes the same folds."""
    by_label = {}
    for i, it in enumerate(items):
        by_label.setdefault(it["label"], []).append(i)
    fold = [0] * len(items)
    for members in by_label.values():
        for r, i in enumerate(sorted(members, key=lambda i: fnv1a64(items[i]["key"]))):
            fold[i] = r % k
    return fold


def corpus_items(corpus):
    """Categorised corpus meshes of CORPUS_SOURCES whose category has at least 2 members."""
    rows = []
    with open(os.path.join(corpus, "manifest.tsv")) as f:
        for row in csv.DictReader(f, delimiter="\t"):
            if row["source"] in CORPUS_SOURCES:
                rows.append({"key": "corpus/" + row["file"], "path": os.path.join(corpus, row["file"]),
                             "label": row["category"].lower(), "source": row["source"]})
    counts = {}
    for r in rows:
        counts[r["label"]] = counts.get(r["label"], 0) + 1
    return sorted((r for r in rows if counts[r["label"]] >= 2), key=lambda r: r["key"])


def psb_items(meshes, ids):
    return [{"key": "psb/" + m, "path": os.path.join(meshes, "psb", "models", "PSB_%s.off" % m),
             "label": c.lower(), "source": "psb"} for m, c in ids]


def render(items, augment, seed, max_angle, views_cmd, cache):
    """uint8 [len(items), augment, 50, SIZE, SIZE] views rendered by dexnet, cached by content."""
    text = "".join(it["path"] + "\t0\n" for it in items)
    tag = hashlib.sha1(("%s|%d|%d|%g|%d" % (text, augment, seed, max_angle, SIZE)).encode()).hexdigest()[:16]
    os.makedirs(cache, exist_ok=True)
    out = os.path.join(cache, "views-%s.npy" % tag)
    if not os.path.exists(out):
        lst = os.path.join(cache, "list-%s.txt" % tag)
        with open(lst, "w") as f:
            f.write(text)
        cmd = views_cmd + [lst, out + ".part", "--augment", str(augment), "--seed", str(seed), "--size", str(SIZE),
                           "--max-angle", str(max_angle)]
        subprocess.run(cmd, check=True, cwd=REPO)
        os.rename(out + ".part", out)
    return np.load(out, mmap_mode="r")


def build_net(torch, arch):
    nn = torch.nn

    def block(cin, cout):
        return [nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU()]

    if arch == "v1":
        # v1: 16-32-64-64, one conv per scale (191 k parameters, 3.2 M multiply-adds per view).
        layers = [*block(1, 16), nn.MaxPool2d(2), *block(16, 32), nn.MaxPool2d(2), *block(32, 64), nn.MaxPool2d(2),
                  *block(64, 64)]
        last = 64
    elif arch == "v1x2":
        # v1 with one more conv and pooling in front, for views of twice the side (64 -> 32 -> ... -> 4).
        layers = [*block(1, 16), nn.MaxPool2d(2), *block(16, 16), nn.MaxPool2d(2), *block(16, 32), nn.MaxPool2d(2),
                  *block(32, 64), nn.MaxPool2d(2), *block(64, 64)]
        last = 64
    elif arch == "deep":
        # Two convs per scale, 16-16, 32-32, 64-64, then 64 (10.3 M multiply-adds per view).
        layers = [*block(1, 16), *block(16, 16), nn.MaxPool2d(2), *block(16, 32), *block(32, 32), nn.MaxPool2d(2),
                  *block(32, 64), *block(64, 64), nn.MaxPool2d(2), *block(64, 64)]
        last = 64
    elif arch == "wide":
        layers = [*block(1, 32), nn.MaxPool2d(2), *block(32, 64), nn.MaxPool2d(2), *block(64, 128), nn.MaxPool2d(2),
                  *block(128, 128)]
        last = 128
    else:
        raise SystemExit("unknown --arch %s" % arch)
    pools = sum(isinstance(m, nn.MaxPool2d) for m in layers)
    side = SIZE >> pools
    if side < 1 or side << pools != SIZE:
        raise SystemExit("--size %d does not divide by the %d poolings of --arch %s" % (SIZE, pools, arch))

    class ViewNet(nn.Module):
        """One view [B, 1, SIZE, SIZE] -> [B, 128] non-negative features."""

        def __init__(self):
            super().__init__()
            self.body = nn.Sequential(*layers, nn.Flatten(), nn.Linear(last * side * side, FEATURES), nn.ReLU())

        def forward(self, x):
            return self.body(x)

    class MultiView(nn.Module):
        """[N, V, 1, SIZE, SIZE] -> (pooled features, class logits), max-pooling like the embedding."""

        def __init__(self, classes):
            super().__init__()
            self.view = ViewNet()
            self.drop = nn.Dropout(0.5)
            self.head = nn.Linear(FEATURES, classes)

        def pooled(self, x):
            n, v = x.shape[:2]
            return self.view(x.reshape(n * v, 1, SIZE, SIZE)).reshape(n, v, FEATURES).max(dim=1).values

        def forward(self, x):
            f = self.pooled(x)
            return f, self.head(self.drop(f))

    return MultiView


def supcon(torch, f, y, temperature):
    """Supervised contrastive loss (Khosla et al. 2020) over the L2-normalised rows of f."""
    z = torch.nn.functional.normalize(f, dim=1)
    sim = z @ z.t() / temperature
    n = len(y)
    eye = torch.eye(n, dtype=torch.bool)
    sim = sim.masked_fill(eye, -1e9)
    log_prob = sim - torch.logsumexp(sim, dim=1, keepdim=True)
    pos = (y[:, None] == y[None, :]) & ~eye
    has = pos.any(1)
    if not bool(has.any()):
        return sim.sum() * 0.0
    mean_pos = (log_prob * pos).sum(1)[has] / pos.sum(1)[has]
    return -mean_pos.mean()


def loo_1nn_pca(pooled, labels, dim=100):
    """Leave-one-out 1-NN accuracy after a PCA to `dim` fitted on the set (as dexnet fits it)."""
    x = pooled.astype(np.float64)
    x = x - x.mean(0)
    u, s, vt = np.linalg.svd(x, full_matrices=False)
    keep = min(dim, int((s > 1e-9 * max(s[0], 1e-30)).sum()))
    z = x @ vt[:keep].T
    d = ((z[:, None, :] - z[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d, np.inf)
    nn = d.argmin(1)
    labels = np.asarray(labels)
    return float((labels[nn] == labels).mean())


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--meshes", default=os.path.join(REPO, "..", "shared", "meshes"))
    ap.add_argument("--corpus", default=os.path.join(REPO, "..", "shared", "corpus"))
    ap.add_argument("--cv-fold", type=int, default=None, help="leave out this fold of the PSB-derived corpus classes")
    ap.add_argument("--cv-folds", type=int, default=3)
    ap.add_argument("--val", action="store_true",
                    help="train on the corpus only and report 1-NN retrieval on the 92 PSB training models")
    ap.add_argument("--no-psb", action="store_true", help="leave the PSB training half out of training")
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--arch", default="v1", choices=["v1", "v1x2", "deep", "wide"])
    ap.add_argument("--size", type=int, default=32, help="side of the rendered views in pixels (dexnet renders at "
                    "the model's input size)")
    ap.add_argument("--augment", type=int, default=8, help="copies of each training mesh (copy 0 unrotated)")
    ap.add_argument("--max-angle", type=float, default=20.0)
    ap.add_argument("--copies", type=int, default=None, help="train on the first N copies only (default: all)")
    ap.add_argument("--render-only", action="store_true", help="render (and cache) the views, then stop")
    ap.add_argument("--classes-per-batch", type=int, default=8)
    ap.add_argument("--per-class", type=int, default=2, help="objects per class in a batch")
    ap.add_argument("--train-views", type=int, default=12, help="random views max-pooled per object and step")
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--supcon", type=float, default=0.5, help="weight of the supervised-contrastive term")
    ap.add_argument("--temperature", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--render-seed", type=int, default=None,
                    help="seed of the rotated copies (default: --seed), to vary the training alone")
    ap.add_argument("--eval-every", type=int, default=5)
    ap.add_argument("--views-cmd", default=None,
                    help="command that renders views (default: cargo run --release --example embed_views --)")
    ap.add_argument("--cache", default=os.path.join(REPO, ".cache-train"))
    ap.add_argument("--out", default=None, help="ONNX file to write (none: no export)")
    ap.add_argument("--save-val", default=None, help="with --val: write the final pooled validation features (.npy)")
    args = ap.parse_args()
    global SIZE
    SIZE = args.size

    import torch

    torch.manual_seed(args.seed)
    torch.set_num_threads(int(os.environ.get("TRAIN_THREADS", "1")))
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(args.seed)

    views_cmd = args.views_cmd.split() if args.views_cmd else ["cargo", "run", "--quiet", "--release", "--example",
                                                                  "embed_views", "--"]
    psb_train, _held_out = psb_split(read_cla(os.path.join(args.meshes, "psb", "classification.cla")), 0)
    corpus = corpus_items(args.corpus)
    psb = psb_items(args.meshes, psb_train)
    # One rendering of everything that may be trained on, shared by every run.
    universe = corpus + psb
    t0 = time.time()
    render_seed = args.seed if args.render_seed is None else args.render_seed
    x_all = render(universe, args.augment, render_seed, args.max_angle, views_cmd, args.cache)
    print("views %s in %.1f s" % (x_all.shape, time.time() - t0), flush=True)
    if args.render_only:
        return
    copies_used = args.copies or args.augment

    derived = [i for i, it in enumerate(corpus) if it["source"] in PSB_DERIVED]
    folds = class_folds([corpus[i] for i in derived], args.cv_folds)
    left_out = set()
    if args.cv_fold is not None:
        left_out = {i for i, f in zip(derived, folds) if f == args.cv_fold}
    train = [i for i in range(len(corpus)) if i not in left_out]
    val = []
    if args.val or args.no_psb:
        val = list(range(len(corpus), len(universe))) if args.val else []
    else:
        train += [i for i in range(len(corpus), len(universe))
                  if universe[i]["key"][len("psb/"):] not in PSB_DUPLICATES_OF_HELD_OUT]
    classes = sorted({universe[i]["label"] for i in train})
    y_all = np.array([classes.index(it["label"]) if it["label"] in classes else -1 for it in universe])
    print("classes %d, train %d (left out: cv fold %s, %d models), val %d" %
          (len(classes), len(train), args.cv_fold, len(left_out), len(val)), flush=True)

    net = build_net(torch, args.arch)(len(classes))
    print("view CNN parameters %d" % sum(p.numel() for p in net.view.parameters()), flush=True)
    batch = args.classes_per_batch * args.per_class
    steps_per_epoch = (len(train) + batch - 1) // batch
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-3)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=args.epochs * steps_per_epoch)
    loss_fn = torch.nn.CrossEntropyLoss(label_smoothing=0.1)
    by_class = {}
    for i in train:
        by_class.setdefault(y_all[i], []).append(i)
    class_ids = sorted(by_class)

    def tensor(x):
        return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32) / 255.0).unsqueeze(2)

    def pooled(idx):
        net.eval()
        out = []
        with torch.no_grad():
            for s in range(0, len(idx), 16):
                out.append(net.pooled(tensor(x_all[idx[s:s + 16], 0])).numpy())
        net.train()
        return np.concatenate(out)

    def report(epoch):
        if not val:
            return
        f = pooled(val)
        labels = [universe[i]["label"] for i in val]
        acc = loo_1nn_pca(f, labels)
        unit = loo_1nn_pca(f / np.maximum(np.linalg.norm(f, axis=1, keepdims=True), 1e-12), labels)
        print("epoch %3d val 1-NN (PSB training half, %d models) %.3f (L2-normalised before the PCA: %.3f)" %
              (epoch, len(val), acc, unit), flush=True)
        if args.save_val and epoch == args.epochs:
            np.save(args.save_val, f)

    t0 = time.time()
    for epoch in range(args.epochs):
        total = 0.0
        for s in range(steps_per_epoch):
            # P classes x K members: balanced classes and positives for the contrastive term.
            cs = rng.choice(class_ids, size=min(args.classes_per_batch, len(class_ids)), replace=False)
            idx = np.concatenate([rng.choice(by_class[c], size=args.per_class, replace=len(by_class[c]) < args.per_class)
                                  for c in cs])
            copies = rng.integers(0, copies_used, size=len(idx))
            views = np.stack([rng.permutation(VIEWS)[:args.train_views] for _ in idx])
            xb = tensor(x_all[idx[:, None], copies[:, None], np.sort(views, axis=1)])
            yb = torch.from_numpy(y_all[idx])
            opt.zero_grad()
            f, logits = net(xb)
            loss = loss_fn(logits, yb)
            if args.supcon > 0:
                loss = loss + args.supcon * supcon(torch, f, yb, args.temperature)
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach())
        print("epoch %3d loss %.3f (%.0f s)" % (epoch + 1, total / steps_per_epoch, time.time() - t0), flush=True)
        if (epoch + 1) % args.eval_every == 0 and epoch + 1 < args.epochs:
            report(epoch + 1)
    report(args.epochs)

    if not args.out:
        return
    # Export the per-view network alone.
    view = net.view.eval()
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    dummy = torch.zeros(VIEWS, 1, SIZE, SIZE)
    torch.onnx.export(view, (dummy,), args.out, input_names=["views"], output_names=["features"],
                      dynamic_axes={"views": {0: "batch"}, "features": {0: "batch"}}, opset_version=17,
                      dynamo=False)
    import onnx
    model = onnx.load(args.out)
    model.doc_string = "dexnet MV-CNN view features: views float32 [batch,1,%d,%d] -> features float32 [batch,128]" % (
        SIZE, SIZE)
    onnx.save(model, args.out)

    # Check ONNX Runtime agrees with torch on real views.
    import onnxruntime as ort
    sess = ort.InferenceSession(args.out, providers=["CPUExecutionProvider"])
    probe = tensor(x_all[:1, 0])[0]
    with torch.no_grad():
        ref = view(probe).numpy()
    got = sess.run(None, {"views": probe.numpy()})[0]
    print("onnx vs torch max abs diff %.2e" % np.abs(ref - got).max())
    data = open(args.out, "rb").read()
    print("wrote %s (%d bytes, sha256 %s)" % (args.out, len(data), hashlib.sha256(data).hexdigest()))


if __name__ == "__main__":
    sys.exit(main())
