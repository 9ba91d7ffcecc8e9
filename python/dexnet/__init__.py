"""Read a dexnet grasp database from Python: numpy arrays straight from the file.

>>> import dexnet
>>> db = dexnet.open("data.redb")
>>> db.objects()[0]["key"]
'formats/cube'
>>> g = db.grasps("formats/cube")          # dict of arrays: center (N, 3), pf (N,), ...
>>> v, f = db.mesh("formats/cube")         # (V, 3) float64, (F, 3) int64

Every call on a :class:`Database` reads one committed snapshot of the file and lets go of it
before returning, so a notebook that keeps ``db`` around never keeps ``dexnet build`` (another
process) out. ``with db.snapshot() as s:`` holds one read transaction for a block of calls, which
then all see the same state; keep such blocks short while a build wants the file.

Frames and units are the command line's: the canonical object frame, metres; ``axis`` is the
unit closing axis along which jaw 1 closes onto ``contacts[:, 0]``; normals are unit and point
into the object. Errors are Python exceptions (:mod:`dexnet.errors`) carrying the command
line's sentence.
"""

from __future__ import annotations

import os
from typing import Any, Dict, Iterator, List, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from . import errors
from ._native import SCHEMA_VERSION, VERSION, onnxruntime_path, use_onnxruntime
from ._native import Snapshot as _NativeSnapshot
from .errors import (
    BusyError,
    DatabaseError,
    Error,
    MissingStageError,
    NoObjectError,
    NoReleaseError,
    SchemaError,
)



def _hand_over_onnxruntime() -> None:
    """Points the embedding code (``similar`` and ``plan`` on a mesh file) at the ONNX Runtime
    library of the installed ``onnxruntime`` package, found without importing it."""
    import glob
    import importlib.util

    try:
        spec = importlib.util.find_spec("onnxruntime")
    except (ImportError, ValueError):
        return
    if spec is None or not spec.submodule_search_locations:
        return
    for folder in spec.submodule_search_locations:
        libs = sorted(
            p
            for pattern in ("libonnxruntime.so*", "libonnxruntime*.dylib", "onnxruntime.dll")
            for p in glob.glob(os.path.join(folder, "capi", pattern))
            if "providers" not in os.path.basename(p)
        )
        if libs:
            use_onnxruntime(libs[0])
            return


_hand_over_onnxruntime()

__version__ = VERSION
__all__ = [
    "open",
    "Database",
    "Snapshot",
    "Object",
    "Mesh",
    "Sdf",
    "Features",
    "SCHEMA_VERSION",
    "Error",
    "DatabaseError",
    "SchemaError",
    "BusyError",
    "NoObjectError",
    "NoReleaseError",
    "MissingStageError",
    "errors",
]

PathLike = Union[str, "os.PathLike[str]"]


class Mesh(NamedTuple):
    """A preprocessed mesh in the canonical frame (metres)."""

    vertices: np.ndarray
    """(V, 3) float64."""
    faces: np.ndarray
    """(F, 3) int64 vertex indices, counter-clockwise seen from outside."""


class Sdf(NamedTuple):
    """A signed distance grid: ``values[i, j, k]`` is the distance (metres, negative inside) at
    ``origin + voxel_size * (i, j, k)``."""

    values: np.ndarray
    """(d, d, d) float32, indexed [i][j][k] along (x, y, z)."""
    origin: np.ndarray
    """(3,) float64: the centre of voxel (0, 0, 0)."""
    voxel_size: float
    """The voxel edge, metres."""
    padding: Optional[int]
    """Cells of padding on each side of the longest axis."""

    def points(self, ijk: np.ndarray) -> np.ndarray:
        """The canonical-frame positions of voxel indices ``ijk`` (..., 3)."""
        return self.origin + self.voxel_size * np.asarray(ijk, dtype=np.float64)


class Features(NamedTuple):
    """Depthmap-gradient features of every grasp (DESIGN 2.5)."""

    values: np.ndarray
    """(N, 2, 2, m, m) float32: contact, gradient direction (x, y), image row, column; or
    (N, 4 m^2) when read with ``flat=True`` (the planner's vector order)."""
    valid: np.ndarray
    """(N,) bool: False where the features could not be computed (values then 0)."""


class _Reader:
    """The read API shared by :class:`Database` (a snapshot per call) and :class:`Snapshot`."""

    def _call(self, method: str, *args: Any, **kwargs: Any) -> Any:
        raise NotImplementedError

    def keys(self, pattern: Optional[str] = None) -> List[str]:
        """Object keys in key order; with ``pattern``, those matching the glob (``*`` any run
        of characters, ``?`` one), e.g. ``"ycb/*"``."""
        return self._call("keys", pattern)

    def objects(self, pattern: Optional[str] = None) -> List[Dict[str, Any]]:
        """One dict per object, as ``dexnet ls --json`` lists them: key, dataset, category,
        split, scanned, vertices, faces, watertight, stages (the stages it has, in build
        order), grasps (count, None before the grasps stage) and best_pf (None until
        labelled). ``pandas.DataFrame(db.objects())`` makes a table of it."""
        return self._call("objects", pattern)

    def info(self, key: str) -> Dict[str, Any]:
        """What ``dexnet show KEY --json`` says of the object (record, preprocessing, SDF
        parameters, grasp count, best P_F), without its ranked grasp list."""
        return self._call("info", key)

    def mesh(self, key: str) -> Mesh:
        """The preprocessed mesh: ``Mesh(vertices (V, 3) float64, faces (F, 3) int64)``."""
        return Mesh(*self._call("mesh", key))

    def sdf(self, key: str) -> Sdf:
        """The signed distance grid: ``Sdf(values (d, d, d) float32 [i][j][k], origin,
        voxel_size, padding)``."""
        return Sdf(*self._call("sdf", key))

    def grasps(self, key: str) -> Dict[str, np.ndarray]:
        """All grasps of one object, in sampling order, as a dict of arrays (N grasps):

        - ``grasp_id`` (N,) int64; ``center``, ``axis`` (N, 3) float64; ``width`` (N,);
          ``contacts``, ``normals`` (N, 2, 3) float64;
        - labels: ``pf`` (N,) float64 (NaN before the quality stage), ``successes``,
          ``samples`` (N,) int64 (-1 before it), ``epsilon`` (N,) float64 (Ferrari-Canny of the
          unperturbed grasp), ``closure`` (N,) bool;
        - once the approaches stage ran for these grasps: ``approach_free`` (N,) uint64 (bit i:
          approach angle i is collision-free), ``approach_best`` (N,) int64 (-1 when none is
          free), ``approach_direction`` (N, 3) (NaN when none), ``approach_clearance`` (N,)
          float32 metres, ``approach_fits`` (N,) bool (width within the opening), ``hand_pf``
          (N,) float64 (the hand-aware P_F; NaN for the ideal jaws) and the scalar
          ``approach_angles``.
        """
        return self._call("grasps", key)

    def features(self, key: str, flat: bool = False) -> Features:
        """The depthmap-gradient features of every grasp: ``Features(values, valid)``, values
        (N, 2, 2, 13, 13) float32 with the default size, or (N, 676) with ``flat``."""
        return Features(*self._call("features", key, flat))

    def embedding(self, key: str, pooled: bool = False) -> np.ndarray:
        """The 100-d shape embedding (float32); with ``pooled``, the CNN's max-pooled features
        before the PCA."""
        return self._call("embedding", key, pooled)

    def training_grasps(self, pattern: Optional[str] = None) -> Dict[str, Any]:
        """Every grasp of the objects matching ``pattern`` (all when None), concatenated in
        key order, in one call and one snapshot: the arrays of :meth:`grasps` with N the total,
        plus ``keys`` (the M object keys, a list) and ``object_index`` (N,) int64, each grasp's
        row in ``keys``. The names match ``dexnet export --format npz``. Objects without grasps
        are listed and add none; approach columns appear when any object has them (filled with
        -1 / NaN / False for grasps without)."""
        return self._call("all_grasps", pattern)

    def similar(
        self, query: PathLike, k: int = 10, scanned: bool = False
    ) -> Dict[str, Any]:
        """The ``k`` nearest stored objects by shape embedding, nearest first, never the query
        itself: ``dexnet similar --json``'s document ``{"query", "model": {"name", "id"},
        "neighbors": [{"key", "category", "distance"}]}`` (``model``: the CNN the index was made
        with). ``query`` is a stored key, or a mesh file (a path object,
        or a string that names no stored object but an existing file), embedded with the
        database's model without changing the database; ``scanned`` keeps a file's scale."""
        key, mesh = self._target(query)
        return self._call("similar", key, mesh, k, scanned)

    def plan(
        self,
        query: PathLike,
        policy: str = "dexnet",
        iterations: int = 2000,
        seed: int = 0,
        neighbors: int = 10,
        bandwidths: Optional[Tuple[float, float, float]] = None,
        grasps: Optional[int] = None,
        top: Optional[int] = 10,
        scanned: bool = False,
    ) -> Dict[str, Any]:
        """Robust grasp planning on one object (``dexnet plan --json``'s document): policy
        ``dexnet`` (correlated, priors from the ``neighbors`` nearest objects), ``thompson`` or
        ``uniform``; ``iterations`` quality samples; ``bandwidths`` (C_g, C_d, C_s) default to
        those ``dexnet experiment`` stored, and the Dex-Net policy shares evidence as it chose
        (the document's ``update_scale`` and ``prior_cap``); ``grasps`` candidates are sampled when the object
        has none stored (and for a mesh file); ``top`` ranked grasps are returned (None: all).
        ``query`` is a key or a mesh file, as for :meth:`similar`."""
        key, mesh = self._target(query)
        return self._call(
            "plan",
            key,
            mesh,
            scanned,
            policy,
            iterations,
            neighbors,
            seed,
            None if bandwidths is None else tuple(float(b) for b in bandwidths),
            grasps,
            top,
        )

    def _target(self, query: PathLike) -> Tuple[Optional[str], Optional[str]]:
        if isinstance(query, os.PathLike):
            return None, os.fspath(query)
        if not isinstance(query, str):
            raise TypeError(f"expected an object key or a mesh file path, not {type(query).__name__}")
        if query not in self and os.path.isfile(query):
            return None, query
        return query, None

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and bool(self._call("contains", key))

    def __getitem__(self, key: str) -> "Object":
        if key not in self:
            # The store's message, with its "did you mean".
            self._call("info", key)
            raise NoObjectError(key)
        return Object(self, key)

    def __len__(self) -> int:
        return len(self.keys())

    def __iter__(self) -> Iterator["Object"]:
        return self.iter_objects()

    def iter_objects(self, pattern: Optional[str] = None) -> Iterator["Object"]:
        """The objects matching ``pattern`` (all when None), one :class:`Object` view at a
        time. The key list is read once; each object's data is read when asked for, so a
        dataset larger than memory streams (``for o in db: g = o.grasps()``). On a Database
        each read opens the file; loop inside ``with db.snapshot() as s:`` to open it once."""
        for key in self.keys(pattern):
            yield Object(self, key)


class Database(_Reader):
    """A dexnet database opened read-only (see :func:`open`). Holds no file handle: each call
    opens the file, reads one snapshot and closes it (about a millisecond), so ``dexnet
    build`` in another process is never kept out while this object sits idle."""

    def __init__(self, path: PathLike, release: Optional[str] = None) -> None:
        self.path: str = os.fspath(path)
        self.release: Optional[str] = release
        # Open once now, so a missing, foreign, damaged or old file fails here.
        _NativeSnapshot(self.path, release).close()

    def snapshot(self) -> "Snapshot":
        """One read transaction for a block of calls, which then all see the same committed
        state: ``with db.snapshot() as s: ...``. The file is held until the block ends (or
        ``close()``): keep it short while a build needs the file."""
        return Snapshot(self.path, self.release)

    @property
    def generation(self) -> int:
        """The dataset generation now committed (advanced by every write transaction)."""
        return self._call("meta")["generation"]

    def meta(self) -> Dict[str, Any]:
        """The ``meta`` table: schema_version, generation, tool_version, created_by."""
        return self._call("meta")

    def _call(self, method: str, *args: Any, **kwargs: Any) -> Any:
        s = _NativeSnapshot(self.path, self.release)
        try:
            return getattr(s, method)(*args, **kwargs)
        finally:
            s.close()

    def __enter__(self) -> "Database":
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def __repr__(self) -> str:
        what = f", release={self.release!r}" if self.release else ""
        return f"dexnet.Database({self.path!r}{what})"


class Snapshot(_Reader):
    """One read transaction: every call sees the same committed state of the file. A context
    manager; :meth:`close` ends it and lets go of the file."""

    def __init__(self, path: PathLike, release: Optional[str] = None) -> None:
        self._s = _NativeSnapshot(os.fspath(path), release)
        self.path: str = self._s.path
        self.release: Optional[str] = release

    @property
    def generation(self) -> int:
        """The dataset generation this snapshot sees."""
        return self._s.generation

    def meta(self) -> Dict[str, Any]:
        """The ``meta`` table as this snapshot sees it."""
        return self._s.meta()

    def close(self) -> None:
        """Ends the read transaction; later calls raise ValueError."""
        self._s.close()

    def _call(self, method: str, *args: Any, **kwargs: Any) -> Any:
        return getattr(self._s, method)(*args, **kwargs)

    def __enter__(self) -> "Snapshot":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "open" if self._s.is_open else "closed"
        return f"<dexnet.Snapshot {self.path!r} generation {self.generation} {state}>"


class Object:
    """One object of a :class:`Database` or :class:`Snapshot`, read lazily: each method reads
    its data when called (in the owner's snapshot, or a fresh one for a Database)."""

    def __init__(self, owner: _Reader, key: str) -> None:
        self._owner = owner
        self.key: str = key

    def info(self) -> Dict[str, Any]:
        """See :meth:`Database.info`."""
        return self._owner.info(self.key)

    def mesh(self) -> Mesh:
        """See :meth:`Database.mesh`."""
        return self._owner.mesh(self.key)

    def sdf(self) -> Sdf:
        """See :meth:`Database.sdf`."""
        return self._owner.sdf(self.key)

    def grasps(self) -> Dict[str, np.ndarray]:
        """See :meth:`Database.grasps`."""
        return self._owner.grasps(self.key)

    def features(self, flat: bool = False) -> Features:
        """See :meth:`Database.features`."""
        return self._owner.features(self.key, flat)

    def embedding(self, pooled: bool = False) -> np.ndarray:
        """See :meth:`Database.embedding`."""
        return self._owner.embedding(self.key, pooled)

    def similar(self, k: int = 10) -> Dict[str, Any]:
        """See :meth:`Database.similar`."""
        return self._owner.similar(self.key, k)

    def plan(self, **kwargs: Any) -> Dict[str, Any]:
        """See :meth:`Database.plan`."""
        return self._owner.plan(self.key, **kwargs)

    def __repr__(self) -> str:
        return f"<dexnet.Object {self.key!r}>"


def open(path: PathLike, release: Optional[str] = None) -> Database:
    """Opens the dexnet database at ``path`` read-only; with ``release``, the frozen contents
    of that named release (objects, meshes, grasps and, if frozen, grids) instead of the live
    dataset. Raises FileNotFoundError, :class:`DatabaseError`, :class:`SchemaError` (a file of
    another schema version: ``dexnet migrate`` upgrades older ones) or
    :class:`NoReleaseError`."""
    return Database(path, release)
