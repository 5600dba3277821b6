"""Compiled creature models reused across creatures of one structure (the evaluation fast path).

Compiling a creature costs more than simulating most of them: the spec is built element by
element through the bindings (about 80 µs a module), copied with the scene's ~180 ground boxes,
and compiled. Two creatures with the same *structure* (the same expressed blueprint indices,
parents and module shapes) compile to models that differ only in a few numbers: body poses,
masses and inertias, hinge anchors, geom sizes and materials, and what the compiler derives from
them. :class:`ModelCache` compiles each structure once, keeps that compiled model, and for every
later creature of the structure writes the creature's values into a copy of it:

* the values of :func:`rem2d_mj.mjcf.creature_parameters` (the ones
  :func:`~rem2d_mj.mjcf.build_spec` puts in the spec), as the compiler stores them (body
  quaternions normalised as ``mjuu_normvec`` does);
* then ``mj_setConst``, the compiler's own last step, recomputes what depends on them (geom
  bounding spheres and boxes, the bodies' bounding-volume trees, subtree masses, inverse weights,
  ``dof_M0``, ``dof_length``, tendon lengths, the light's offsets);
* and the model statistics (``stat``: centre, extent, mean size, mass and inertia), which the
  compiler computes after ``mj_setConst`` and ``mj_setConst`` leaves alone, are computed here with
  the compiler's formulas, its sums in its order.

The result is the model a fresh compile gives, byte for byte (``mj_saveModel``):
``tests/test_model_cache.py`` checks it on random creatures of every encoding and on the shipped
elites, with their fitness, and the cache checks it itself on the first structures it compiles
(``checks``), so a MuJoCo build that rounds differently turns reuse off instead of changing a
result. A structure seen for the first time is compiled as before.

Where the C library of :mod:`rem2d_mj._c_loop` is built (the ``native`` argument), the writes,
``mj_setConst``, the statistics and the reset after it are one call into ``_reparametrise.c``:
the same operations on the same doubles, about a third of the re-parametrisation's time less.
"""

from __future__ import annotations

import ctypes
import logging
from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from rem2d_mj import _libmujoco
from rem2d_mj.mjcf import CreatureParameters, build_spec, creature_parameters, names
from rem2d_mj.modules import ModuleType
from rem2d_mj.morphology import Morphology
from rem2d_mj.terrain import TerrainConfig

__all__ = ["CACHE_SIZE", "ModelCache", "Structure", "structure"]

CACHE_SIZE = 128  # compiled structures kept per cache (~170 KB each)
SELF_CHECKS = 8  # first compiled structures re-derived and compared with the compiler's model
WRAPPER_POOL_SIZE = 80  # MjModel wrappers kept, one per model size (the sizes of a population fit)
_EPS = 1e-14  # mjEPS of MuJoCo's compiler (user_util.h)
_MIN_BODY_SIZE = 1e-5  # m: the compiler's floor on a body's size in the model statistics

log = logging.getLogger(__name__)

# one entry per expressed module: (blueprint index, parent index or -1, is a disc)
Structure = tuple[tuple[int, int, bool], ...]
# where the C library (rem2d_mj._c_loop.library) comes from, or None where there is none
NativeLibrary = Callable[[], "ctypes.CDLL | None"]

_P = ctypes.c_void_p


class _NativeStructure(ctypes.Structure):
    """``rem2d_structure`` of ``_reparametrise.c``: an :class:`_Entry`'s element ids and size candidates."""

    _fields_ = [
        ("n", ctypes.c_int), ("bodies", _P), ("hinges", _P), ("geoms", _P),
        ("ncand", ctypes.c_int), ("cand_body", _P), ("cand_point", _P), ("cand_geom", _P),
        ("nseg", ctypes.c_int), ("seg_start", _P), ("seg_body", _P),
    ]


def structure(morphology: Morphology) -> Structure:
    """What a creature's compiled model depends on besides its modules' parameters."""
    return tuple(
        (m.index, -1 if m.parent is None else m.parent, m.node.module.type is ModuleType.DISC)
        for m in morphology.modules
    )


class _Entry:
    """One compiled structure: the raw ``mjModel*`` it compiled to and where its elements are."""

    __slots__ = (
        "bodies",
        "geoms",
        "hinges",
        "native",
        "native_arrays",
        "raw",
        "reach_body",
        "reach_geom",
        "reach_of",
        "reach_point",
        "reach_slot",
        "reach_start",
        "sizes",
    )

    def __init__(self, raw: int, sizes: bytes) -> None:
        self.raw = raw
        self.sizes = sizes

    def locate(self, model: mujoco.MjModel, morphology: Morphology) -> None:
        """Find the modules' elements by name in ``model``, a copy of this entry's model."""

        def ids(kind: mujoco.mjtObj, field: str, modules: tuple[Any, ...]) -> np.ndarray:
            found = [mujoco.mj_name2id(model, kind, names(m.index)[field]) for m in modules]
            return np.array(found, dtype=np.int64)

        modules = morphology.modules
        self.bodies = ids(mujoco.mjtObj.mjOBJ_BODY, "body", modules)  # per module
        self.hinges = ids(mujoco.mjtObj.mjOBJ_JOINT, "joint", modules[1:])
        self.geoms = ids(mujoco.mjtObj.mjOBJ_GEOM, "geom", modules)
        # The candidates for each body's size in the model statistics (the compiler's setStat): the
        # distance from the body's com to each of its joints' anchors and its children's, and
        # from it to each of its geoms plus the geom's bounding radius. Grouped by body (bodies
        # 1 ... nbody - 1, each has at least one): ``reach_body`` is the body, ``reach_point``
        # the point (into anchors then geom centres), ``reach_slot`` / ``reach_geom`` where the
        # geoms' radii are added, and ``reach_start`` where each body's candidates start.
        joint_body = model.jnt_bodyid.astype(np.int64)
        geoms_off_world = np.flatnonzero(model.geom_bodyid > 0)
        parent = model.body_parentid[joint_body]
        body = np.concatenate((joint_body, parent, model.geom_bodyid[geoms_off_world]))
        joints = np.arange(model.njnt)
        point = np.concatenate((joints, joints, model.njnt + geoms_off_world))
        geom = np.concatenate((np.full(2 * model.njnt, -1), geoms_off_world))
        keep = np.flatnonzero(body > 0)
        order = keep[np.argsort(body[keep], kind="stable")]
        self.reach_body, self.reach_point = body[order], point[order]
        self.reach_slot = np.flatnonzero(geom[order] >= 0)
        self.reach_geom = geom[order][self.reach_slot]
        self.reach_start = np.flatnonzero(np.diff(self.reach_body, prepend=0))
        self.reach_of = self.reach_body[self.reach_start]  # the bodies, 1 ... nbody - 1
        # the same for the C path: every candidate's geom (-1: a joint anchor), all as int64
        candidate_geom = np.full(len(self.reach_body), -1, dtype=np.int64)
        candidate_geom[self.reach_slot] = self.reach_geom
        arrays = [np.ascontiguousarray(a, dtype=np.int64) for a in (
            self.bodies, self.hinges, self.geoms, self.reach_body, self.reach_point, candidate_geom,
            self.reach_start, self.reach_of)]
        self.native_arrays = arrays  # kept alive: the structure points into them
        b, h, g, cb, cp, cg, ss, sb = (a.ctypes.data for a in arrays)
        self.native = _NativeStructure(
            n=len(self.bodies), bodies=b, hinges=h, geoms=g, ncand=len(self.reach_body), cand_body=cb,
            cand_point=cp, cand_geom=cg, nseg=len(self.reach_start), seg_start=ss, seg_body=sb,
        )


def _saved(model: mujoco.MjModel) -> bytes:
    """The model as ``mj_saveModel`` writes it."""
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()


def _normalized(quat: np.ndarray) -> np.ndarray:
    """``mjuu_normvec(quat, 4)`` row by row, operation for operation. Shape (n, 4)."""
    q0, q1, q2, q3 = quat.T
    norm = q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3
    rescale = (norm >= _EPS) & (np.abs(np.sqrt(norm) - 1.0) > _EPS)
    if not rescale.any():
        return quat
    out = quat.copy()
    out[rescale] /= np.sqrt(norm[rescale])[:, None]
    return out


def _set_statistics(model: mujoco.MjModel, data: mujoco.MjData, entry: _Entry) -> None:
    """``model.stat`` as the compiler computes it after ``mj_setConst`` (which leaves it alone).

    ``data`` is at ``qpos0`` with the kinematics, ``com`` quantities and mass matrix computed, as
    ``mj_setConst`` leaves it. Sums run in the compiler's order; minima and maxima do not depend
    on the order, so they are taken with numpy.
    """
    stat = model.stat
    rbound = model.geom_rbound
    xipos, xanchor, geom_xpos = data.xipos, data.xanchor, data.geom_xpos
    # the bounding box of bodies, inertial frames, joint anchors, sites and geom spheres
    # (every geom here has a bounding sphere: there are no planes)
    points = np.concatenate((data.xpos[1:], xipos[1:], xanchor, data.site_xpos))
    low = np.minimum(points.min(axis=0), (geom_xpos - rbound[:, None]).min(axis=0))
    high = np.maximum(points.max(axis=0), (geom_xpos + rbound[:, None]).max(axis=0))
    stat.center[:] = (low + high) * 0.5
    span = (high - low).tolist()
    extent = max(1e-5, max(span[0], max(span[1], span[2]))) if high[0] > low[0] else float(stat.extent)
    # a body's size: its largest com-joint distance (its own joints and its children's), and its
    # geoms' bounding spheres around its com (the maximum does not depend on the order either)
    reach = _distances(xipos[entry.reach_body], np.concatenate((xanchor, geom_xpos))[entry.reach_point])
    reach[entry.reach_slot] += rbound[entry.reach_geom]
    size = np.zeros(model.nbody)
    size[entry.reach_of] = np.maximum.reduceat(reach, entry.reach_start)
    nbody = model.nbody
    if nbody > 1:
        meansize = 0.0
        for share in (np.maximum(size[1:], _MIN_BODY_SIZE) / (nbody - 1)).tolist():
            meansize += share
        stat.meansize = meansize
        extent = max(extent, 2 * meansize)
        meanmass = 0.0
        for mass in model.body_mass[1:].tolist():
            meanmass += mass
        stat.meanmass = meanmass / (nbody - 1)
    stat.extent = extent
    if model.nv:
        meaninertia = 0.0
        for value in data.M[model.M_rowadr + model.M_rownnz - 1].tolist():
            meaninertia += value
        stat.meaninertia = meaninertia / model.nv


def _distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``mju_dist3`` row by row. Shapes (m, 3) -> (m,)."""
    d = a - b
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])


class ModelCache:
    """Compiled models of creatures, one per structure, re-parametrised for each creature.

    A model returned by :meth:`model` lives in a wrapper shared by all models of its sizes: it
    is valid until the next call, and its by-name lookups through the bindings are stale (use
    ``mujoco.mj_name2id``). Its values are those of a fresh ``build_spec(...).compile()``.

    Args:
        terrain: the course the creatures are built on.
        timestep: the physics step written into the models (s); ``None`` keeps the scene's.
        capacity: compiled structures kept (least recently used ones are dropped).
        checks: how many of the first compiled structures are also re-derived from their own
            values and compared with what the compiler made, byte for byte; on a difference the
            cache stops reusing models (``is_reusing`` turns false) and compiles every creature.
        native: gives the C library whose ``rem2d_reparametrise`` (``_reparametrise.c``) does the
            re-parametrisation after the ``MjData`` is reset (the writes, ``mj_setConst``, the
            statistics, the reset) in one call, the same model bit for bit; ``None``, or where it
            gives ``None``, the bindings and numpy do it.

    Raises:
        RuntimeError: when the C fast path (:func:`rem2d_mj._libmujoco.available`) is missing.

    Attributes:
        hits: calls of :meth:`model` that reused a compiled structure.
        misses: calls that compiled one.
        is_reusing: false after a self-check failed (see ``checks``).
    """

    def __init__(
        self,
        terrain: TerrainConfig,
        timestep: float | None,
        capacity: int = CACHE_SIZE,
        checks: int = SELF_CHECKS,
        native: NativeLibrary | None = None,
    ) -> None:
        if not _libmujoco.available():
            raise RuntimeError("ModelCache: MuJoCo's C library was not found; use the compiling path")
        self._delete = _libmujoco.raw_deleter()  # bound now: __del__ may run at interpreter exit
        self._terrain = terrain
        self._timestep = timestep
        self._capacity = capacity
        self._entries: OrderedDict[Structure, _Entry] = OrderedDict()
        self._wrappers: OrderedDict[bytes, mujoco.MjModel] = OrderedDict()
        self._holds: dict[bytes, Structure] = {}  # which structure each wrapper holds
        self._materials: dict[str, int] = {}
        self._checks_left = checks
        self._native = native
        self._native_library: ctypes.CDLL | None = None
        self._native_function: Any = None
        self.is_reusing = True
        self.hits = 0
        self.misses = 0

    def __del__(self) -> None:
        delete = getattr(self, "_delete", None)
        if delete is None:  # __init__ stopped before binding it: nothing was compiled
            return
        for entry in getattr(self, "_entries", {}).values():
            delete(entry.raw)

    def forget(self) -> None:
        """Drop every compiled structure (the next creature of each is compiled again)."""
        for entry in self._entries.values():
            self._delete(entry.raw)
        self._entries.clear()
        self._holds.clear()

    @property
    def hit_rate(self) -> float:
        """Share of :meth:`model` calls that reused a compiled structure (0 before any)."""
        total = self.hits + self.misses
        return self.hits / total if total else 0.0

    def model(
        self,
        morphology: Morphology,
        data_for: Callable[[mujoco.MjModel], mujoco.MjData],
        *,
        key: Structure | None = None,
    ) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The compiled model of ``morphology`` and a reset ``MjData`` for it (from ``data_for``);
        ``key``: ``structure(morphology)`` where the caller has it already."""
        if key is None:
            key = structure(morphology)
        entry = self._entries.get(key)
        if entry is None:
            self.misses += 1
            return self._compile(key, morphology, data_for)
        self.hits += 1
        self._entries.move_to_end(key)
        model = self._wrapper(entry, key, fresh=False)
        data = self._reparametrise(entry, model, morphology, data_for)
        return model, data

    def _reparametrise(
        self,
        entry: _Entry,
        model: mujoco.MjModel,
        morphology: Morphology,
        data_for: Callable[[mujoco.MjModel], mujoco.MjData],
    ) -> mujoco.MjData:
        """Write ``morphology``'s values into ``model`` (of its structure) and derive the rest."""
        values = creature_parameters(morphology)
        native = self._native_reparametrise()
        if native is not None:
            data = data_for(model)
            matid = np.array([self._materials[name] for name in values.material], dtype=np.intc)
            # values.table: one row per module, the C side's rem2d_values in its order
            if not native(model._address, data._address, ctypes.byref(entry.native), values.table.ctypes.data,
                          matid.ctypes.data):
                return data
            # a MuJoCo error in C: the Python path below meets it again and raises it
        self._write(entry, model, values)
        data = data_for(model)  # reset: the state the compiler's mj_setConst starts from
        mujoco.mj_setConst(model, data)
        _set_statistics(model, data, entry)
        mujoco.mj_resetData(model, data)
        return data

    def _native_reparametrise(self) -> Any:
        """``rem2d_reparametrise`` of the C library, bound once per library; ``None`` without one."""
        library = self._native() if self._native is not None else None
        if library is None:
            return None
        if library is not self._native_library:
            function = library.rem2d_reparametrise
            function.argtypes = [_P, _P, ctypes.POINTER(_NativeStructure), _P, _P]
            function.restype = ctypes.c_int
            self._native_library, self._native_function = library, function
        return self._native_function

    def _compile(
        self, key: Structure, morphology: Morphology, data_for: Callable[[mujoco.MjModel], mujoco.MjData]
    ) -> tuple[mujoco.MjModel, mujoco.MjData]:
        spec = build_spec(morphology, self._terrain, timestep=self._timestep)
        raw = _libmujoco.compile_raw(spec)
        if not raw:
            spec.compile()  # raises the bindings' error for this spec
            raise RuntimeError("ModelCache: mj_compile failed where MjSpec.compile did not")
        entry = _Entry(raw, _libmujoco.raw_sizes(raw))
        model = self._wrapper(entry, key, fresh=True)
        if not self.is_reusing:
            self._delete(raw)
            return model, data_for(model)
        if not self._materials:
            kind = mujoco.mjtObj.mjOBJ_MATERIAL
            self._materials = {mujoco.mj_id2name(model, kind, i): i for i in range(model.nmat)}
        entry.locate(model, morphology)
        if self._checks_left:
            self._checks_left -= 1
            self._check(entry, model, morphology, data_for)
            if not self.is_reusing:
                self._delete(raw)
                return model, data_for(model)
        self._entries[key] = entry
        while len(self._entries) > self._capacity:
            _, old = self._entries.popitem(last=False)
            self._delete(old.raw)
        return model, data_for(model)

    def _check(
        self,
        entry: _Entry,
        model: mujoco.MjModel,
        morphology: Morphology,
        data_for: Callable[[mujoco.MjModel], mujoco.MjData],
    ) -> None:
        """Re-derive a freshly compiled model from its own values; stop reusing if it changes.

        Guards against a MuJoCo build whose compiler rounds differently from the formulas here
        (fused multiply-adds, another version): the cache then compiles every creature.
        """
        compiled = _saved(model)
        self._reparametrise(entry, model, morphology, data_for)
        if _saved(model) != compiled:
            self.is_reusing = False
            log.warning(
                "model cache: re-derived model differs from MuJoCo %s's compiler; compiling every creature",
                mujoco.__version__,
            )
            _libmujoco.copy_raw_into(model, entry.raw)

    def _wrapper(self, entry: _Entry, key: Structure, *, fresh: bool) -> mujoco.MjModel:
        """The wrapper of ``entry``'s sizes, holding a copy of its compiled model (``key``'s).

        With ``fresh`` the copy is made even when the wrapper already holds ``key`` (whose
        values another creature's may have replaced).
        """
        sizes = entry.sizes
        model = self._wrappers.get(sizes)
        if model is None:
            model = _libmujoco.wrap_raw_copy(entry.raw)
            self._wrappers[sizes] = model
            while len(self._wrappers) > WRAPPER_POOL_SIZE:
                dropped, _ = self._wrappers.popitem(last=False)
                self._holds.pop(dropped, None)
        elif fresh or self._holds.get(sizes) != key:
            _libmujoco.copy_raw_into(model, entry.raw)
        self._wrappers.move_to_end(sizes)
        self._holds[sizes] = key
        return model

    def _write(self, entry: _Entry, model: mujoco.MjModel, values: CreatureParameters) -> None:
        """Set the creature's own values, as the compiler would have set them."""
        bodies = entry.bodies
        model.body_pos[bodies] = values.body_pos
        model.body_quat[bodies] = _normalized(values.body_quat)
        model.jnt_pos[entry.hinges] = values.joint_pos[1:]
        model.body_mass[bodies] = values.mass
        model.body_inertia[bodies] = values.inertia
        model.geom_size[entry.geoms] = values.geom_size
        model.geom_matid[entry.geoms] = [self._materials[name] for name in values.material]

