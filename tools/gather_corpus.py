#!/usr/bin/env python3
"""Helper of tools/gather_corpus.sh: unpacks the downloaded registry packages into a corpus and
writes its manifest. Python 3 standard library only; run it through gather_corpus.sh, which does
the downloads (the sub-commands below are its steps and can be rerun by hand).

Sub-commands (OUT is the corpus folder; each source step writes OUT/.parts/<source>.tsv, the
manifest rows of that source, and OUT/.parts/<source>.json, its counts):
  pybullet ARCHIVE OUT VERSION
      ARCHIVE: a pybullet wheel (.whl) or sdist (.tar.gz). Copies every object folder of
      pybullet_data/random_urdfs (URDF, OBJ, MTL, unchanged) to OUT/pybullet_random/random/<id>/.
      One row per URDF; faces and watertight are those of its visual mesh(es).
  sweethome3d ROOT OUT
      ROOT: a folder where the sweethome3d-furniture deb (and, if downloaded, the sweethome3d deb)
      were unpacked with dpkg-deb -x, plus ROOT/versions.txt ("package version" lines). Reads the
      furniture catalogues (usr/share/sweethome3d/furniture/*.sh3f and the default catalogue inside
      usr/share/sweethome3d/sweethome3d.jar) and copies each OBJ model with the files it uses to
      OUT/sweethome3d/<category>/<name>/. Models in other formats are skipped and counted.
  kicad ROOT OUT VERSION
      ROOT: a folder holding usr/share/kicad/3dmodels/*.3dshapes/*.wrl and
      usr/share/doc/kicad-packages3d/copyright taken out of the kicad-packages3d deb. Moves each
      .wrl to OUT/kicad/<library>/<name>.wrl.
  manifest OUT SOURCE...
      Writes OUT/manifest.tsv from the parts of the named sources (sorted by source, then file)
      and prints the counts.
  stats FILE...
      Prints faces and watertight of OBJ, VRML or URDF files (for checking by hand).

Manifest columns (as in shared/corpus/manifest.tsv): source, category, file (relative to OUT),
faces, watertight, licence, origin, simplified (always "no").
  faces       triangle count after fan triangulation: the sum of (n - 2) over every polygon with
              n >= 3 corners. OBJ: every "f" line. VRML 2.0: every IndexedFaceSet that is drawn
              (Transform, Group, Switch's chosen child, LOD's first level; USE counts again),
              polygons split by -1 in coordIndex.
  watertight  "yes" when, after merging vertices that have exactly the same position (after the
              VRML transforms) and dropping triangles that then have two equal corners, every
              undirected edge belongs to exactly two triangles; "no" otherwise.
  A file that these readers cannot read (unknown syntax, indices out of range, VRML 1.0, PROTO,
  primitive nodes such as Box) gets "-" in both columns and is counted as unparsed.
"""

import collections
import hashlib
import json
import math
import multiprocessing
import os
import posixpath
import re
import shutil
import sys
import tarfile
import unicodedata
import xml.etree.ElementTree as ET
import zipfile

HEADER = ["source", "category", "file", "faces", "watertight", "licence", "origin", "simplified"]


class ParseError(Exception):
    pass


# ----------------------------------------------------------------------------------------------
# Surface statistics shared by the OBJ and VRML readers


class Surface:
    """Triangles over vertices merged by exact position."""

    def __init__(self):
        self.ids = {}
        self.faces = 0
        self.edges = []

    def vertex_ids(self, points):
        ids = self.ids
        return [ids.setdefault(p, len(ids)) for p in points]

    def polygon(self, poly):
        n = len(poly)
        if n < 3:
            return
        self.faces += n - 2
        edges = self.edges
        a = poly[0]
        for i in range(1, n - 1):
            b = poly[i]
            c = poly[i + 1]
            if a == b or b == c or a == c:
                continue
            edges.append((a << 32) | b if a < b else (b << 32) | a)
            edges.append((b << 32) | c if b < c else (c << 32) | b)
            edges.append((a << 32) | c if a < c else (c << 32) | a)

    def triangles(self, first, second, third):
        """Same as polygon() for many triangles at once (given as three lists of corner ids)."""
        self.faces += len(first)
        tris = [
            (a, b, c) for a, b, c in zip(first, second, third) if a != b and b != c and a != c
        ]
        self.edges.extend([(a << 32) | b if a < b else (b << 32) | a for a, b, _ in tris])
        self.edges.extend([(b << 32) | c if b < c else (c << 32) | b for _, b, c in tris])
        self.edges.extend([(a << 32) | c if a < c else (c << 32) | a for a, _, c in tris])

    def result(self):
        if not self.edges:
            return self.faces, "no"
        counts = collections.Counter(self.edges)
        closed = all(v == 2 for v in counts.values())
        return self.faces, "yes" if closed else "no"


def obj_stats(data):
    """(faces, watertight) of an OBJ file's bytes."""
    data = data.replace(b"\\\r\n", b" ").replace(b"\\\n", b" ")
    positions = []
    faces = []
    for line in data.splitlines():
        line = line.strip()
        if line.startswith(b"v ") or line.startswith(b"v\t"):
            parts = line.split()
            if len(parts) < 4:
                raise ParseError("vertex with fewer than three coordinates")
            try:
                positions.append((float(parts[1]), float(parts[2]), float(parts[3])))
            except ValueError:
                raise ParseError("bad vertex coordinate")
        elif line.startswith(b"f ") or line.startswith(b"f\t"):
            faces.append((line.split()[1:], len(positions)))
    surface = Surface()
    ids = surface.vertex_ids(positions)
    total = len(ids)
    for corners, seen in faces:
        poly = []
        for corner in corners:
            try:
                i = int(corner.split(b"/", 1)[0])
            except ValueError:
                raise ParseError("bad face index")
            if i == 0:
                raise ParseError("face index 0")
            i = i - 1 if i > 0 else seen + i
            if i < 0 or i >= total:
                raise ParseError("face index out of range")
            poly.append(ids[i])
        surface.polygon(poly)
    return surface.result()


# ----------------------------------------------------------------------------------------------
# VRML 2.0 (VRML97) reader: just enough of the grammar to find the drawn IndexedFaceSets

VRML_TOKEN = re.compile(rb'[\s,]*("(?:[^"\\]|\\.)*"|[\[\]{}]|[^\s,\[\]{}"]+)', re.S)
VRML_COMMENT_OR_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"|#[^\n\r]*', re.S)
NUMBER_START = b"0123456789+-."
GROUP_NODES = {b"Group", b"Anchor", b"Billboard", b"Collision", b"CADAssembly", b"CADPart"}
PRIMITIVES = {b"Box", b"Cone", b"Cylinder", b"Sphere", b"ElevationGrid", b"Extrusion", b"Text"}


class Node:
    __slots__ = ("type", "fields")

    def __init__(self, type_, fields):
        self.type = type_
        self.fields = fields


class Numbers:
    """Raw text of a bracketed list of numbers, parsed on demand."""

    __slots__ = ("raw",)

    def __init__(self, raw):
        self.raw = raw


class VrmlParser:
    def __init__(self, data):
        if data.startswith(b"#VRML V1.0"):
            raise ParseError("VRML 1.0")
        if not data.startswith(b"#VRML V2.0"):
            raise ParseError("no VRML 2.0 header")
        if b'"' in data:
            data = VRML_COMMENT_OR_STRING.sub(
                lambda m: m.group(0) if m.group(0)[:1] == b'"' else b"", data
            )
        else:
            data = re.sub(rb"#[^\n\r]*", b"", data)
        self.data = data
        self.pos = 0
        self.defs = {}

    def peek(self):
        m = VRML_TOKEN.match(self.data, self.pos)
        return m.group(1) if m else None

    def next(self):
        m = VRML_TOKEN.match(self.data, self.pos)
        if not m:
            return None
        self.pos = m.end()
        return m.group(1)

    def expect(self):
        t = self.next()
        if t is None:
            raise ParseError("unexpected end of file")
        return t

    def scene(self):
        nodes = []
        while True:
            t = self.next()
            if t is None:
                return nodes
            if t == b"ROUTE":
                for _ in range(3):
                    self.expect()
                continue
            nodes.append(self.node(t))

    def node(self, t):
        if t == b"USE":
            name = self.expect()
            if name not in self.defs:
                raise ParseError("USE of an undefined name")
            return self.defs[name]
        if t == b"DEF":
            name = self.expect()
            node = self.node(self.expect())
            self.defs[name] = node
            return node
        if t == b"NULL":
            return None
        if t in (b"PROTO", b"EXTERNPROTO"):
            raise ParseError("PROTO")
        if t[:1] in b'[]{}"' or t[:1] in NUMBER_START:
            raise ParseError("node expected")
        if self.expect() != b"{":
            raise ParseError("{ expected after " + t.decode("latin-1"))
        fields = {}
        while True:
            name = self.expect()
            if name == b"}":
                return Node(t, fields)
            if name == b"ROUTE":
                for _ in range(3):
                    self.expect()
                continue
            if name in (b"PROTO", b"EXTERNPROTO", b"IS"):
                raise ParseError("PROTO")
            if name[:1] in b'[]{"' or name[:1] in NUMBER_START:
                raise ParseError("field name expected")
            fields[name] = self.value()

    def value(self):
        t = self.peek()
        if t is None:
            raise ParseError("unexpected end of file")
        if t == b"[":
            self.next()
            first = self.peek()
            if first is None:
                raise ParseError("unexpected end of file")
            if first == b"]":
                self.next()
                return []
            if first[:1] in NUMBER_START:
                end = self.data.find(b"]", self.pos)
                if end < 0:
                    raise ParseError("unclosed [")
                raw = self.data[self.pos : end]
                self.pos = end + 1
                return Numbers(raw)
            if first[:1] == b'"' or first in (b"TRUE", b"FALSE"):
                items = []
                while True:
                    t = self.expect()
                    if t == b"]":
                        return items
                    items.append(t)
            items = []
            while True:
                t = self.expect()
                if t == b"]":
                    return items
                items.append(self.node(t))
        if t[:1] in NUMBER_START:
            nums = []
            while True:
                t = self.peek()
                if t is None or t[:1] not in NUMBER_START:
                    break
                nums.append(self.next())
            return Numbers(b" ".join(nums))
        if t[:1] == b'"' or t in (b"TRUE", b"FALSE"):
            return self.next()
        if t in (b"DEF", b"USE", b"NULL"):
            return self.node(self.next())
        if t in b"]{}":
            raise ParseError("value expected")
        self.next()
        if self.peek() == b"{":
            return self.node(t)
        return t


def floats(value):
    if isinstance(value, Numbers):
        try:
            return [float(x) for x in value.raw.replace(b",", b" ").split()]
        except ValueError:
            raise ParseError("bad number")
    if value is None or value == []:
        return []
    raise ParseError("numbers expected")


def ints(value):
    if isinstance(value, Numbers):
        try:
            return [int(x) for x in value.raw.replace(b",", b" ").split()]
        except ValueError:
            raise ParseError("bad index")
    if value is None or value == []:
        return []
    raise ParseError("indices expected")


def mat_mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def translation(v):
    return [[1, 0, 0, v[0]], [0, 1, 0, v[1]], [0, 0, 1, v[2]], [0, 0, 0, 1]]


def scaling(v):
    return [[v[0], 0, 0, 0], [0, v[1], 0, 0], [0, 0, v[2], 0], [0, 0, 0, 1]]


def rotation(r):
    x, y, z, a = r
    n = math.sqrt(x * x + y * y + z * z)
    if n == 0 or a == 0:
        return translation((0, 0, 0))
    x, y, z = x / n, y / n, z / n
    c, s = math.cos(a), math.sin(a)
    t = 1 - c
    return [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y, 0],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x, 0],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c, 0],
        [0, 0, 0, 1],
    ]


def field_floats(fields, name, default):
    v = floats(fields.get(name)) if name in fields else []
    return v[: len(default)] if len(v) >= len(default) else list(default)


def transform_matrix(f):
    t = field_floats(f, b"translation", (0, 0, 0))
    c = field_floats(f, b"center", (0, 0, 0))
    r = field_floats(f, b"rotation", (0, 0, 1, 0))
    s = field_floats(f, b"scale", (1, 1, 1))
    so = field_floats(f, b"scaleOrientation", (0, 0, 1, 0))
    neg_so = so[:3] + [-so[3]]
    m = translation(t)
    for step in (
        translation(c),
        rotation(r),
        rotation(so),
        scaling(s),
        rotation(neg_so),
        translation([-x for x in c]),
    ):
        m = mat_mul(m, step)
    return m


def children(value):
    if value is None:
        return []
    if isinstance(value, Node):
        return [value]
    if isinstance(value, list):
        return [v for v in value if isinstance(v, Node)]
    return []


def drawn_face_sets(node, matrix, out, depth=0):
    if node is None:
        return
    if depth > 200:
        raise ParseError("nesting too deep")
    t, f = node.type, node.fields
    if t == b"Transform":
        m = transform_matrix(f)
        m = m if matrix is None else mat_mul(matrix, m)
        for c in children(f.get(b"children")):
            drawn_face_sets(c, m, out, depth + 1)
    elif t in GROUP_NODES:
        for c in children(f.get(b"children")):
            drawn_face_sets(c, matrix, out, depth + 1)
    elif t == b"Switch":
        which = floats(f.get(b"whichChoice")) if b"whichChoice" in f else [-1]
        choice = children(f.get(b"choice"))
        w = int(which[0]) if which else -1
        if 0 <= w < len(choice):
            drawn_face_sets(choice[w], matrix, out, depth + 1)
    elif t == b"LOD":
        levels = children(f.get(b"level"))
        if levels:
            drawn_face_sets(levels[0], matrix, out, depth + 1)
    elif t == b"Shape":
        g = f.get(b"geometry")
        if isinstance(g, Node):
            if g.type == b"IndexedFaceSet":
                out.append((matrix, g))
            elif g.type in PRIMITIVES:
                raise ParseError("primitive geometry node " + g.type.decode())
    elif t == b"Inline":
        raise ParseError("Inline")


def vrml_stats(data):
    """(faces, watertight) of a VRML 2.0 file's bytes."""
    parser = VrmlParser(data)
    scene = parser.scene()
    sets = []
    for node in scene:
        drawn_face_sets(node, None, sets)
    if not sets:
        raise ParseError("no IndexedFaceSet")
    surface = Surface()
    cache = {}
    for matrix, ifs in sets:
        coord = ifs.fields.get(b"coord")
        if not isinstance(coord, Node):
            raise ParseError("IndexedFaceSet without coord")
        key = id(coord)
        if key not in cache:
            pts = floats(coord.fields.get(b"point"))
            if len(pts) % 3:
                raise ParseError("point count not a multiple of three")
            cache[key] = pts
        pts = cache[key]
        it = iter(pts)
        triples = zip(it, it, it)
        if matrix is not None:
            (a, b, c, d), (e, f_, g, h), (i, j, k, l) = matrix[0], matrix[1], matrix[2]
            triples = [
                (a * x + b * y + c * z + d, e * x + f_ * y + g * z + h, i * x + j * y + k * z + l)
                for x, y, z in triples
            ]
        ids = surface.vertex_ids(triples)
        n = len(ids)
        index = ints(ifs.fields.get(b"coordIndex"))
        if index and index[-1] != -1:
            index.append(-1)
        count = len(index) // 4
        if (
            index
            and len(index) % 4 == 0
            and index[3::4].count(-1) == count
            and min(index[0::4] + index[1::4] + index[2::4]) >= 0
            and max(index) < n
        ):
            # only triangles: the common case, done in bulk
            surface.triangles(
                [ids[i] for i in index[0::4]],
                [ids[i] for i in index[1::4]],
                [ids[i] for i in index[2::4]],
            )
            continue
        poly = []
        for idx in index:
            if idx < 0:
                surface.polygon(poly)
                poly = []
            elif idx >= n:
                raise ParseError("coordIndex out of range")
            else:
                poly.append(ids[idx])
        surface.polygon(poly)
    return surface.result()


def urdf_visual_meshes(data):
    root = ET.fromstring(data)
    names = []
    for visual in root.iter("visual"):
        for mesh in visual.iter("mesh"):
            name = mesh.get("filename")
            if name:
                names.append(name)
    return names


def file_stats(path):
    """(faces, watertight) or ("-", "-", reason) for an OBJ, WRL or URDF file."""
    lower = path.lower()
    try:
        with open(path, "rb") as fh:
            data = fh.read()
        if lower.endswith(".obj"):
            return obj_stats(data)
        if lower.endswith(".wrl"):
            return vrml_stats(data)
        if lower.endswith(".urdf"):
            meshes = urdf_visual_meshes(data)
            if not meshes:
                raise ParseError("URDF without a visual mesh")
            faces, closed = 0, "yes"
            for m in meshes:
                if m.startswith("package://") or m.startswith("file://") or os.path.isabs(m):
                    raise ParseError("mesh path not relative")
                mp = os.path.join(os.path.dirname(path), m)
                if not mp.lower().endswith(".obj"):
                    raise ParseError("visual mesh not OBJ")
                with open(mp, "rb") as fh:
                    f, w = obj_stats(fh.read())
                faces += f
                closed = closed if w == "yes" else "no"
            return faces, closed
        raise ParseError("unknown format")
    except (ParseError, OSError, ET.ParseError, RecursionError) as e:
        return "-", "-", str(e) or type(e).__name__


# ----------------------------------------------------------------------------------------------
# Helpers


def slug(text):
    s = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii")
    s = re.sub(r"[^A-Za-z0-9]+", "_", s).strip("_").lower()
    return s[:80].rstrip("_") or "unnamed"


def tsv_safe(text):
    return re.sub(r"\s+", "_", text.strip())


def parse_properties(data):
    """A Java .properties file (ISO-8859-1 with \\uXXXX escapes) as a dict."""
    text = data.decode("latin-1")
    lines = re.split(r"\r\n|\r|\n", text)
    out = {}
    i = 0
    while i < len(lines):
        line = lines[i].lstrip(" \t\f")
        i += 1
        if not line or line[0] in "#!":
            continue
        while (len(line) - len(line.rstrip("\\"))) % 2 == 1:
            line = line[:-1]
            if i < len(lines):
                line += lines[i].lstrip(" \t\f")
                i += 1
            else:
                break
        k = 0
        while k < len(line):
            ch = line[k]
            if ch == "\\":
                k += 2
                continue
            if ch in "=: \t\f":
                break
            k += 1
        key, rest = line[:k], line[k:]
        rest = rest.lstrip(" \t\f")
        if rest[:1] in ("=", ":"):
            rest = rest[1:].lstrip(" \t\f")
        out[unescape(key)] = unescape(rest)
    return out


def unescape(s):
    if "\\" not in s:
        return s
    out = []
    k = 0
    while k < len(s):
        ch = s[k]
        if ch != "\\":
            out.append(ch)
            k += 1
            continue
        nxt = s[k + 1 : k + 2]
        if nxt == "u" and re.fullmatch(r"[0-9A-Fa-f]{4}", s[k + 2 : k + 6] or ""):
            out.append(chr(int(s[k + 2 : k + 6], 16)))
            k += 6
            continue
        out.append({"t": "\t", "n": "\n", "r": "\r", "f": "\f"}.get(nxt, nxt))
        k += 2
    return "".join(out)


def dep5_rules(text):
    """[(patterns, licence)] of a machine-readable debian/copyright, in file order."""
    rules = []
    for para in re.split(r"\n[ \t]*\n", text):
        fields = {}
        last = None
        for line in para.splitlines():
            if line[:1] in (" ", "\t") and last:
                fields[last] += "\n" + line.strip()
            elif ":" in line:
                last, value = line.split(":", 1)
                last = last.strip()
                fields[last] = value.strip()
        if "Files" in fields and "License" in fields:
            lic = fields["License"].split("\n", 1)[0].strip()
            rules.append((fields["Files"].split(), lic))
    return rules


def dep5_licence(rules, path):
    """The licence of the last Files paragraph matching path ('*' matches '/' too)."""
    lic = None
    for patterns, l in rules:
        for p in patterns:
            rx = "".join(".*" if c == "*" else "." if c == "?" else re.escape(c) for c in p)
            if re.fullmatch(rx, path):
                lic = l
    return lic


def write_part(out, source, rows, summary):
    parts = os.path.join(out, ".parts")
    os.makedirs(parts, exist_ok=True)
    rows.sort(key=lambda r: r[2])
    tmp = os.path.join(parts, source + ".tsv.tmp")
    with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        for r in rows:
            fh.write("\t".join(str(x) for x in r) + "\n")
    os.replace(tmp, os.path.join(parts, source + ".tsv"))
    summary["objects"] = len(rows)
    summary["unparsed"] = sum(1 for r in rows if r[3] == "-")
    summary["watertight"] = sum(1 for r in rows if r[4] == "yes")
    summary["categories"] = len({r[1] for r in rows})
    tmp = os.path.join(parts, source + ".json.tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=1, sort_keys=True)
    os.replace(tmp, os.path.join(parts, source + ".json"))
    print_summary(source, summary)


def print_summary(source, s):
    skipped = s.get("skipped", {})
    print(
        f"  {source}: {s['objects']} objects in {s['categories']} categories"
        f" ({s['watertight']} watertight, {s['unparsed']} unparsed by the face counter)"
        f"; skipped {sum(skipped.values())}"
        + (": " + ", ".join(f"{n} {why}" for why, n in sorted(skipped.items())) if skipped else "")
    )
    for why, examples in sorted(s.get("unparsed_examples", {}).items()):
        print(f"    unparsed ({why}): {', '.join(examples[:5])}")
    for note in s.get("notes", []):
        print(f"    note: {note}")


def stats_rows(items, jobs):
    """items: [(relative name, path)]; returns file_stats of each path, in order."""
    paths = [p for _, p in items]
    if jobs > 1 and len(paths) > 50:
        with multiprocessing.Pool(jobs) as pool:
            stats = pool.map(file_stats, paths, chunksize=8)
    else:
        stats = [file_stats(p) for p in paths]
    return stats


def drop_empty(items, stats, skipped, remove):
    """Leaves out objects whose mesh has no face at all (placeholders), deleting their files."""
    kept_items, kept_stats, kept_index = [], [], []
    for n, (item, st) in enumerate(zip(items, stats)):
        if st[0] == 0:
            skipped["mesh without faces"] += 1
            remove(item[1])
        else:
            kept_items.append(item)
            kept_stats.append(st)
            kept_index.append(n)
    return kept_items, kept_stats, kept_index


def default_jobs():
    return max(1, min(4, os.cpu_count() or 1))


def note_unparsed(summary, stats, names):
    ex = summary.setdefault("unparsed_examples", {})
    for s, name in zip(stats, names):
        if s[0] == "-":
            ex.setdefault(s[2], []).append(name)


# ----------------------------------------------------------------------------------------------
# Sources

PYBULLET_MEMBER = re.compile(r"(?:^|/)pybullet_data/random_urdfs/([^/]+)/([^/]+)$")


def cmd_pybullet(archive, out, version):
    source, category = "pybullet_random", "random"
    dest_root = os.path.join(out, source)
    if os.path.exists(dest_root):
        shutil.rmtree(dest_root)
    files = collections.defaultdict(dict)
    if archive.endswith(".whl") or archive.endswith(".zip"):
        with zipfile.ZipFile(archive) as z:
            for info in z.infolist():
                m = PYBULLET_MEMBER.search(info.filename)
                if m and not info.is_dir() and not m.group(2).startswith("."):
                    files[m.group(1)][m.group(2)] = z.read(info)
    else:
        with tarfile.open(archive) as t:
            for info in t:
                m = PYBULLET_MEMBER.search(info.name)
                if m and info.isfile() and not m.group(2).startswith("."):
                    files[m.group(1)][m.group(2)] = t.extractfile(info).read()
    if not files:
        raise SystemExit(f"gather_corpus: no pybullet_data/random_urdfs in {archive}")
    skipped = collections.Counter()
    items = []
    for obj_id in sorted(files):
        members = files[obj_id]
        urdfs = sorted(n for n in members if n.lower().endswith(".urdf"))
        if not urdfs:
            skipped["folder without URDF"] += 1
            continue
        d = os.path.join(dest_root, category, slug(obj_id) if obj_id != slug(obj_id) else obj_id)
        os.makedirs(d, exist_ok=True)
        for name, data in members.items():
            with open(os.path.join(d, name), "wb") as fh:
                fh.write(data)
        for u in urdfs:
            items.append((os.path.relpath(os.path.join(d, u), out), os.path.join(d, u)))
    stats = stats_rows(items, default_jobs())
    items, stats, _ = drop_empty(
        items, stats, skipped, lambda p: shutil.rmtree(os.path.dirname(p))
    )
    rows = []
    licence, origin = "zlib(pybullet)", f"pypi:pybullet=={version}"
    for (rel, _), s in zip(items, stats):
        rows.append([source, category, rel, s[0], s[1], licence, origin, "no"])
    summary = {"skipped": dict(skipped), "archive": os.path.basename(archive)}
    note_unparsed(summary, stats, [r for r, _ in items])
    write_part(out, source, rows, summary)


MODEL_REF_MTL = re.compile(
    rb"^\s*(map_\w+|bump|disp|decal|refl|norm)\s+(.+?)\s*$", re.M | re.I
)
MTLLIB = re.compile(rb"^\s*mtllib\s+(.+?)\s*$", re.M)


def mtl_texture_names(rest):
    """Candidate file names of a map_* statement: the whole rest of the line, then its last word."""
    rest = rest.decode("utf-8", "replace")
    words = rest.split()
    cands = [rest]
    if words:
        cands.append(words[-1])
    return cands


def sh3d_catalogues(root):
    """[(archive path, properties member, package, source-tree path prefix)]"""
    cats = []
    fdir = os.path.join(root, "usr/share/sweethome3d/furniture")
    if os.path.isdir(fdir):
        for name in sorted(os.listdir(fdir)):
            if name.lower().endswith(".sh3f"):
                stem = name[: -len(".sh3f")]
                cats.append(
                    (os.path.join(fdir, name), "PluginFurnitureCatalog.properties",
                     "sweethome3d-furniture", stem + "/")
                )
    jar = os.path.join(root, "usr/share/sweethome3d/sweethome3d.jar")
    if os.path.isfile(jar):
        cats.append(
            (jar, "com/eteks/sweethome3d/io/DefaultFurnitureCatalog.properties", "sweethome3d",
             "src/")
        )
    return cats


def cmd_sweethome3d(root, out):
    source = "sweethome3d"
    versions = {}
    with open(os.path.join(root, "versions.txt"), encoding="utf-8") as fh:
        for line in fh:
            if line.strip():
                pkg, ver = line.split()
                versions[pkg] = ver
    rules = {}
    for pkg in versions:
        cp = os.path.join(root, "usr/share/doc", pkg, "copyright")
        if os.path.isfile(cp):
            with open(cp, encoding="utf-8", errors="replace") as fh:
                rules[pkg] = dep5_rules(fh.read())
    dest_root = os.path.join(out, source)
    if os.path.exists(dest_root):
        shutil.rmtree(dest_root)
    skipped = collections.Counter()
    notes = []
    entries = []
    for archive, props_name, pkg, tree_prefix in sh3d_catalogues(root):
        if pkg not in versions:
            continue
        z = zipfile.ZipFile(archive)
        try:
            props = parse_properties(z.read(props_name))
        except KeyError:
            notes.append(f"{os.path.basename(archive)} has no {props_name}")
            continue
        indices = sorted(
            {int(k.split("#", 1)[1]) for k in props
             if re.fullmatch(r"(id|model)#\d+", k)}
        )
        members = set(z.namelist())
        seen_models = set()
        for n in indices:
            model = props.get(f"model#{n}", "")
            ident = props.get(f"id#{n}", f"{os.path.basename(archive)}#{n}")
            if not model:
                skipped["entry without model"] += 1
                continue
            if "://" in model or model.startswith("jar:"):
                skipped["model outside the catalogue archive"] += 1
                continue
            path = model.lstrip("/")
            ext = posixpath.splitext(path)[1].lower()
            if ext != ".obj":
                skipped[f"not OBJ ({ext or 'no extension'})"] += 1
                continue
            if path not in members:
                skipped["model file missing from the archive"] += 1
                continue
            if path in seen_models:
                skipped["same model file as an earlier entry"] += 1
                continue
            seen_models.add(path)
            entries.append({
                "archive": archive, "path": path, "id": ident, "pkg": pkg,
                "tree": tree_prefix,
                "name": props.get(f"name#{n}") or ident.split("#")[-1],
                "category": props.get(f"category#{n}") or "uncategorised",
                "creator": props.get(f"creator#{n}", ""),
                "multipart": props.get(f"multiPartModel#{n}", "false").strip().lower() == "true",
            })
        z.close()
    # unique folder names within a category
    for e in entries:
        e["cat"] = slug(e["category"])
        e["slug"] = slug(e["name"])
    groups = collections.Counter((e["cat"], e["slug"]) for e in entries)
    dupes = 0
    for e in entries:
        if groups[(e["cat"], e["slug"])] > 1:
            e["slug"] = e["slug"] + "__" + slug(e["id"])
            dupes += 1
    taken = collections.Counter()
    for e in entries:
        key = (e["cat"], e["slug"])
        taken[key] += 1
        if taken[key] > 1:
            e["slug"] += f"_{taken[key]}"
    if dupes:
        notes.append(f"{dupes} models share a name within their category; their folders end in __<slug of the catalogue id>")
    missing_refs = 0
    outside_refs = 0
    items = []
    licences = []
    zips = {}
    for e in entries:
        if e["archive"] not in zips:
            z = zipfile.ZipFile(e["archive"])
            zips[e["archive"]] = (z, set(z.namelist()))
        z, members = zips[e["archive"]]
        model_dir = posixpath.dirname(e["path"])
        prefix = model_dir + "/" if model_dir else ""
        want = {e["path"]}
        if e["multipart"] and model_dir:
            want |= {m for m in members if m.startswith(prefix) and not m.endswith("/")}
        # follow references: mtllib in the OBJ, texture maps in each MTL
        obj_data = z.read(e["path"])
        refs_missing = False
        mtls = []
        for m in MTLLIB.finditer(obj_data):
            name = m.group(1).decode("utf-8", "replace")
            cand = posixpath.normpath(posixpath.join(model_dir, name))
            if cand in members:
                mtls.append(cand)
            else:
                # some exporters write several names on one mtllib line
                found = False
                for w in name.split():
                    c2 = posixpath.normpath(posixpath.join(model_dir, w))
                    if c2 in members:
                        mtls.append(c2)
                        found = True
                refs_missing |= not found
        for mtl in mtls:
            want.add(mtl)
            mdir = posixpath.dirname(mtl)
            for m in MODEL_REF_MTL.finditer(z.read(mtl)):
                found = False
                for name in mtl_texture_names(m.group(2)):
                    cand = posixpath.normpath(posixpath.join(mdir, name.replace("\\", "/")))
                    if cand in members:
                        want.add(cand)
                        found = True
                        break
                refs_missing |= not found
        if refs_missing:
            missing_refs += 1
        dest = os.path.join(dest_root, e["cat"], e["slug"])
        os.makedirs(dest, exist_ok=True)
        for member in sorted(want):
            if prefix and not member.startswith(prefix):
                outside_refs += 1
                continue
            rel = member[len(prefix):]
            if rel.startswith("../") or rel.startswith("/") or "/../" in rel:
                outside_refs += 1
                continue
            target = os.path.join(dest, *rel.split("/"))
            os.makedirs(os.path.dirname(target), exist_ok=True)
            with open(target, "wb") as fh:
                fh.write(z.read(member))
        obj_rel = e["path"][len(prefix):]
        full = os.path.join(dest, *obj_rel.split("/"))
        items.append((os.path.relpath(full, out), full))
        lic = dep5_licence(rules.get(e["pkg"], []), e["tree"] + e["path"]) or "see-copyright"
        creator = tsv_safe(e["creator"])
        licences.append(f"{lic}({creator})" if creator else lic)
    for z, _ in zips.values():
        z.close()
    if missing_refs:
        notes.append(f"{missing_refs} models reference a material or texture file that is not in the archive (copied anyway)")
    if outside_refs:
        notes.append(f"{outside_refs} referenced files lie outside their model's folder and were not copied")
    stats = stats_rows(items, default_jobs())
    items, stats, kept = drop_empty(
        items, stats, skipped, lambda p: shutil.rmtree(os.path.dirname(p))
    )
    entries = [entries[n] for n in kept]
    licences = [licences[n] for n in kept]
    rows = []
    for e, (rel, _), s, lic in zip(entries, items, stats, licences):
        origin = f"debian:{e['pkg']}={versions[e['pkg']]}"
        rows.append([source, e["cat"], rel, s[0], s[1], lic, origin, "no"])
    summary = {"skipped": dict(skipped), "notes": notes, "versions": versions}
    note_unparsed(summary, stats, [r for r, _ in items])
    write_part(out, source, rows, summary)


def cmd_kicad(root, out, version):
    source = "kicad"
    base = os.path.join(root, "usr/share/kicad/3dmodels")
    cp = os.path.join(root, "usr/share/doc/kicad-packages3d/copyright")
    rules = []
    if os.path.isfile(cp):
        with open(cp, encoding="utf-8", errors="replace") as fh:
            rules = dep5_rules(fh.read())
    dest_root = os.path.join(out, source)
    if os.path.exists(dest_root):
        shutil.rmtree(dest_root)
    skipped = collections.Counter()
    items, rels = [], []
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames.sort()
        for name in sorted(filenames):
            if not name.lower().endswith(".wrl"):
                continue
            full = os.path.join(dirpath, name)
            rel = os.path.relpath(full, base).replace(os.sep, "/")
            parts = rel.split("/")
            if len(parts) != 2 or not parts[0].endswith(".3dshapes"):
                skipped["not directly in a *.3dshapes folder"] += 1
                continue
            lib = parts[0][: -len(".3dshapes")]
            d = os.path.join(dest_root, lib)
            os.makedirs(d, exist_ok=True)
            target = os.path.join(d, name)
            os.replace(full, target)
            items.append((os.path.relpath(target, out), target))
            rels.append(rel)
    stats = stats_rows(items, default_jobs())
    items, stats, kept = drop_empty(items, stats, skipped, os.remove)
    rels = [rels[n] for n in kept]
    rows = []
    origin = f"debian:kicad-packages3d={version}"
    lic_counts = collections.Counter()
    for (rel, _), tree_rel, s in zip(items, rels, stats):
        lic = dep5_licence(rules, tree_rel) or "see-copyright"
        lic_counts[lic] += 1
        lib = rel.split("/")[1]
        rows.append([source, lib, rel, s[0], s[1], lic, origin, "no"])
    summary = {"skipped": dict(skipped), "licences": dict(lic_counts)}
    summary["notes"] = ["licences: " + ", ".join(f"{n} {l}" for l, n in sorted(lic_counts.items()))]
    note_unparsed(summary, stats, [r for r, _ in items])
    write_part(out, source, rows, summary)


def cmd_manifest(out, sources):
    rows = []
    total = 0
    print("Corpus counts:")
    for source in sources:
        part = os.path.join(out, ".parts", source + ".tsv")
        with open(part, encoding="utf-8") as fh:
            rows.extend(line.rstrip("\n").split("\t") for line in fh if line.strip())
        with open(os.path.join(out, ".parts", source + ".json"), encoding="utf-8") as fh:
            s = json.load(fh)
        print_summary(source, s)
        total += s["objects"]
    rows.sort(key=lambda r: (r[0], r[2]))
    tmp = os.path.join(out, "manifest.tsv.tmp")
    with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("\t".join(HEADER) + "\n")
        for r in rows:
            fh.write("\t".join(r) + "\n")
    os.replace(tmp, os.path.join(out, "manifest.tsv"))
    print(f"  total: {total} objects in {len(sources)} sources; manifest: {os.path.join(out, 'manifest.tsv')}")


def cmd_stats(paths):
    for p in paths:
        s = file_stats(p)
        print("\t".join(str(x) for x in s) + "\t" + p)


def main(argv):
    if not argv:
        print(__doc__)
        return 2
    cmd, args = argv[0], argv[1:]
    if cmd == "pybullet" and len(args) == 3:
        cmd_pybullet(*args)
    elif cmd == "sweethome3d" and len(args) == 2:
        cmd_sweethome3d(*args)
    elif cmd == "kicad" and len(args) == 3:
        cmd_kicad(*args)
    elif cmd == "manifest" and len(args) >= 1:
        cmd_manifest(args[0], args[1:])
    elif cmd == "stats" and args:
        cmd_stats(args)
    elif cmd == "helper-hash":
        with open(__file__, "rb") as fh:
            print(hashlib.sha256(fh.read()).hexdigest()[:16])
    else:
        print(__doc__, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
