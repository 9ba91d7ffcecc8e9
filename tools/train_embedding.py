#!/usr/bin/env python3
"""Trains the view CNN of the shape embedding (DESIGN 2.6) and exports it to ONNX.

The views come from dexnet itself: this script writes a mesh list and runs the `embed_views`
example (tools/embed_views.rs), which canonicalises each mesh and renders its 50 depth views
exactly as `dexnet` does, into a .npy file. A small CNN maps one 32x32 view to a 128-d
non-negative feature vector; during training the features of an object's 50 views are
max-pooled (as the embedding does) and a linear layer classifies the PSB category. Only the
per-view CNN is exported: input `views` float32 [batch, 1, 32, 32], output `features` float32
[batch, 128], batch dynamic.

Data: the labelled Princeton Shape Benchmark models in ../shared/meshes/psb (16 classes, 177
models), split per class by a stable hash (see `split`): fold 0 trains on the even ranks and
leaves the odd ranks (85 models) for the retrieval evaluation (tools/eval_retrieval.rs), which
never sees them in training. `--val` further holds out every fourth training model to choose
the number of epochs; the shipped model is then trained on the whole training half.

Seeded: numpy and torch seeds are fixed and torch runs with deterministic algorithms, and the
views are a function of the meshes, so a rerun with the same versions and thread count should
give the same weights (TRAIN_THREADS, default 2, sets the thread count).

Usage (from the repository root, with torch, onnx and onnxruntime installed):

    python3 tools/train_embedding.py [--fold 0] [--epochs 60] [--val] [--out fixtures/models/dexnet-mvcnn32-v1.onnx]
"""

import argparse
import hashlib
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VIEWS = 50
SIZE = 32
FEATURES = 128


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


def split(models, fold):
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


def render(meshes_dir, ids, augment, seed, max_angle, views_cmd):
    """uint8 [len(ids), augment, 50, 32, 32] views rendered by dexnet."""
    with tempfile.TemporaryDirectory() as tmp:
        lst = os.path.join(tmp, "list.txt")
        with open(lst, "w") as f:
            for m in ids:
                f.write(os.path.join(meshes_dir, "psb", "models", "PSB_%s.off" % m) + "\t0\n")
        out = os.path.join(tmp, "views.npy")
        cmd = views_cmd + [lst, out, "--augment", str(augment), "--seed", str(seed), "--size", str(SIZE),
                           "--max-angle", str(max_angle)]
        subprocess.run(cmd, check=True, cwd=REPO)
        return np.load(out)


def build_net(torch):
    nn = torch.nn

    def block(cin, cout):
        return [nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU()]

    class ViewNet(nn.Module):
        """One view [B, 1, 32, 32] -> [B, 128] non-negative features."""

        def __init__(self):
            super().__init__()
            self.body = nn.Sequential(
                *block(1, 16), nn.MaxPool2d(2),   # 16 x 16
                *block(16, 32), nn.MaxPool2d(2),  # 8 x 8
                *block(32, 64), nn.MaxPool2d(2),  # 4 x 4
                *block(64, 64),
                nn.Flatten(),
                nn.Linear(64 * 4 * 4, FEATURES),
                nn.ReLU(),
            )

        def forward(self, x):
            return self.body(x)

    class MultiView(nn.Module):
        """[N, V, 1, 32, 32] -> class logits, max-pooling the view features like the embedding."""

        def __init__(self, classes):
            super().__init__()
            self.view = ViewNet()
            self.drop = nn.Dropout(0.5)
            self.head = nn.Linear(FEATURES, classes)

        def forward(self, x):
            n, v = x.shape[:2]
            f = self.view(x.reshape(n * v, 1, SIZE, SIZE)).reshape(n, v, FEATURES)
            return self.head(self.drop(f.max(dim=1).values))

    return MultiView


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--meshes", default=os.path.join(REPO, "..", "shared", "meshes"))
    ap.add_argument("--fold", type=int, default=0, choices=[0, 1])
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--augment", type=int, default=16, help="rotated copies of each training mesh")
    ap.add_argument("--max-angle", type=float, default=20.0)
    ap.add_argument("--batch", type=int, default=8, help="objects per step")
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--view-drop", type=float, default=0.5,
                    help="train each step on a random subset of at least this fraction of the 50 views")
    ap.add_argument("--val", action="store_true", help="hold out every 4th training model and report its accuracy")
    ap.add_argument("--views-cmd", default=None,
                    help="command that renders views (default: cargo run --release --example embed_views --)")
    ap.add_argument("--out", default=os.path.join(REPO, "fixtures", "models", "dexnet-mvcnn32-v1.onnx"))
    args = ap.parse_args()

    import torch

    torch.manual_seed(args.seed)
    torch.set_num_threads(int(os.environ.get("TRAIN_THREADS", "2")))
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(args.seed)

    views_cmd = args.views_cmd.split() if args.views_cmd else ["cargo", "run", "--quiet", "--release", "--example",
                                                                  "embed_views", "--"]
    models = read_cla(os.path.join(args.meshes, "psb", "classification.cla"))
    classes = sorted({c for _, c in models})
    train, evaluate = split(models, args.fold)
    val = []
    if args.val:
        kept = []
        by_class = {}
        for m, c in train:
            by_class.setdefault(c, []).append(m)
        for c in sorted(by_class):
            for r, m in enumerate(by_class[c]):
                (val if r % 4 == 3 else kept).append((m, c))
        train = kept
    print("classes %d, train %d, val %d, held out for retrieval %d" % (len(classes), len(train), len(val),
                                                                      len(evaluate)), flush=True)

    t0 = time.time()
    x_train = render(args.meshes, [m for m, _ in train], args.augment, args.seed, args.max_angle, views_cmd)
    y_train = np.array([classes.index(c) for _, c in train])
    x_val = render(args.meshes, [m for m, _ in val], 1, 0, 0.0, views_cmd) if val else None
    y_val = np.array([classes.index(c) for _, c in val])
    print("rendered in %.1f s: %s" % (time.time() - t0, x_train.shape), flush=True)

    net = build_net(torch)(len(classes))
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-3)
    steps_per_epoch = (len(train) + args.batch - 1) // args.batch
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=args.epochs * steps_per_epoch)
    # Classes range from 2 to 16 training models: weight the loss by inverse frequency.
    counts = np.bincount(y_train, minlength=len(classes)).astype(np.float64)
    weights = torch.tensor(np.where(counts > 0, counts.sum() / np.maximum(counts, 1) / len(classes), 0.0),
                           dtype=torch.float32)
    loss_fn = torch.nn.CrossEntropyLoss(weight=weights, label_smoothing=0.1)

    def batch_tensor(x):
        return torch.from_numpy(x.astype(np.float32) / 255.0).unsqueeze(2)

    def accuracy(x, y):
        net.eval()
        with torch.no_grad():
            pred = net(batch_tensor(x[:, 0])).argmax(1).numpy()
        net.train()
        return float((pred == y).mean())

    for epoch in range(args.epochs):
        order = rng.permutation(len(train))
        total = 0.0
        for s in range(steps_per_epoch):
            idx = order[s * args.batch:(s + 1) * args.batch]
            copies = rng.integers(0, args.augment, size=len(idx))
            xb = x_train[idx, copies]
            if args.view_drop < 1.0:
                keep = rng.integers(int(round(args.view_drop * VIEWS)), VIEWS + 1)
                xb = xb[:, np.sort(rng.permutation(VIEWS)[:keep])]
            xb = batch_tensor(xb)
            yb = torch.from_numpy(y_train[idx])
            opt.zero_grad()
            loss = loss_fn(net(xb), yb)
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(idx)
        msg = "epoch %3d loss %.3f" % (epoch + 1, total / len(train))
        if val and ((epoch + 1) % 5 == 0 or epoch + 1 == args.epochs):
            msg += " val acc %.3f" % accuracy(x_val, y_val)
        print(msg, flush=True)

    print("train acc (canonical copy) %.3f" % accuracy(x_train, y_train))
    if val:
        print("val acc %.3f (%d models)" % (accuracy(x_val, y_val), len(val)))
    # The held-out half is only ever looked at here, after training, as a figure to report.
    x_held = render(args.meshes, [m for m, _ in evaluate], 1, 0, 0.0, views_cmd)
    y_held = np.array([classes.index(c) for _, c in evaluate])
    print("held-out classification acc %.3f (%d models, fold %d)" % (accuracy(x_held, y_held), len(evaluate),
                                                                    args.fold))

    # Export the per-view network alone.
    view = net.view.eval()
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    dummy = torch.zeros(VIEWS, 1, SIZE, SIZE)
    torch.onnx.export(view, (dummy,), args.out, input_names=["views"], output_names=["features"],
                      dynamic_axes={"views": {0: "batch"}, "features": {0: "batch"}}, opset_version=17,
                      dynamo=False)
    import onnx
    model = onnx.load(args.out)
    model.doc_string = "dexnet MV-CNN view features: views float32 [batch,1,32,32] -> features float32 [batch,128]"
    onnx.save(model, args.out)

    # Check ONNX Runtime agrees with torch on real views.
    import onnxruntime as ort
    sess = ort.InferenceSession(args.out, providers=["CPUExecutionProvider"])
    probe = batch_tensor(x_train[:1, 0])[0]
    with torch.no_grad():
        ref = view(probe).numpy()
    got = sess.run(None, {"views": probe.numpy()})[0]
    print("onnx vs torch max abs diff %.2e" % np.abs(ref - got).max())
    data = open(args.out, "rb").read()
    print("wrote %s (%d bytes, sha256 %s)" % (args.out, len(data), hashlib.sha256(data).hexdigest()))


if __name__ == "__main__":
    sys.exit(main())
