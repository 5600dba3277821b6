"""Fast paths through MuJoCo's public C API, for the evaluation hot loop.

The Python bindings cost more than MuJoCo itself in two places that an evaluation hits every time:

* **Profiling timers.** The bindings install ``mjcb_time``, so every ``mj_step`` reads the clock
  about 30 times to fill ``data.timer``; that was measured at about 2 µs per physics step (a
  5–6 % of a random creature's evaluation). :func:`timers_off` clears the callback for the
  duration of a ``with`` block and puts it back afterwards; physics results are unchanged, only
  ``data.timer`` stops accumulating inside the block.
* **Model wrappers.** ``MjSpec.compile()`` spends about 0.15 ms compiling and 0.5 ms building the
  Python ``MjModel`` wrapper (a numpy view per field). :func:`compile_into` compiles with
  ``mj_compile`` and copies the result into an existing wrapper of the same sizes with
  ``mj_copyModel``, so wrappers are made once per model size and reused. The same calls keep
  compiled models without a wrapper (:func:`compile_raw`, :func:`copy_raw_into`,
  :func:`wrap_raw_copy`, :func:`raw_deleter`) for :mod:`rem2d_mj._model_cache`.

Both go through :mod:`ctypes` to the shared library the bindings themselves load, and through a
few private members of the bindings (:data:`PRIVATE_MEMBERS`), which a new MuJoCo release may
rename. Nothing of this is touched when the module is imported: at first use (:func:`available`,
or the first call of a fast path) the library is loaded and checked (the callback is set, the
size fields are where the bindings say they are, a model compiled and wrapped through the C API
has the bindings' sizes). When the library cannot be found, a private member is missing or a
check fails, :func:`available` is false and every function here falls back to the plain
bindings, with identical results: compiling with ``MjSpec.compile``, no shared wrappers or
``MjData`` (:func:`sizes` is ``None``), timers left on.

Also here, because it is the other tweak below the bindings that the evaluation makes:
:func:`fix_mmap_threshold`, glibc's ``mallopt``.
"""

from __future__ import annotations

import ctypes
import glob
import logging
import os
import sys
from collections import OrderedDict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

__all__ = [
    "PRIVATE_MEMBERS",
    "available",
    "compile_into",
    "compile_raw",
    "copy_raw_into",
    "fix_mmap_threshold",
    "library_path",
    "raw_deleter",
    "raw_sizes",
    "sizes",
    "timers_off",
    "wrap_raw_copy",
]

# the bindings' private members the fast paths use (checked at first use; renamed -> plain bindings);
# MjData's address is for rem2d_mj._c_loop, which runs only where these fast paths do
PRIVATE_MEMBERS = (
    ("MjData", "_address"),
    ("MjModel", "_address"),
    ("MjModel", "_from_model_ptr"),
    ("MjModel", "_size_fields"),
    ("MjModel", "_sizes"),
    ("MjSpec", "_address"),
)
M_MMAP_THRESHOLD = -3  # glibc mallopt parameter
MMAP_THRESHOLD = 128 * 1024  # bytes: glibc's initial threshold, kept fixed
_CHECK_XML = (
    '<mujoco><worldbody><body><joint/><geom size=".1 .2" type="capsule"/></body></worldbody></mujoco>'
)

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class _FastPaths:
    """The checked library, the number of size fields at the head of ``mjModel`` and ``mjcb_time``."""

    lib: ctypes.CDLL
    n_sizes: int
    time_callback: ctypes.c_void_p


def _library_paths() -> list[str]:
    """The shared libraries next to the bindings that may be MuJoCo's."""
    folder = os.path.dirname(mujoco.__file__)
    paths = sorted(glob.glob(os.path.join(folder, "libmujoco.so*")))
    paths += sorted(glob.glob(os.path.join(folder, "libmujoco*.dylib")))
    return paths + sorted(glob.glob(os.path.join(folder, "mujoco.dll")))


@lru_cache(maxsize=1)
def _fast() -> _FastPaths | None:
    """The fast paths, loaded and checked at the first call; ``None`` where they cannot be used."""
    missing = [
        f"mujoco.{owner}.{name}"
        for owner, name in PRIVATE_MEMBERS
        if not hasattr(getattr(mujoco, owner), name)
    ]
    if missing:
        log.debug("MuJoCo fast paths off: the bindings lack %s", ", ".join(missing))
        return None
    for path in _library_paths():
        try:
            lib = ctypes.CDLL(path)
            _declare(lib)
            fast = _FastPaths(lib, len(mujoco.MjModel._size_fields), ctypes.c_void_p.in_dll(lib, "mjcb_time"))
            if _self_check(fast):
                return fast
        except (OSError, AttributeError, TypeError, ValueError) as exc:  # not the library the bindings load
            log.debug("MuJoCo fast paths: %s does not pass (%s: %s)", path, type(exc).__name__, exc)
    log.debug("MuJoCo fast paths off: no usable MuJoCo library next to %s", mujoco.__file__)
    return None


def _declare(lib: ctypes.CDLL) -> None:
    lib.mj_compile.restype = ctypes.c_void_p
    lib.mj_compile.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    lib.mj_copyModel.restype = ctypes.c_void_p
    lib.mj_copyModel.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    lib.mj_deleteModel.restype = None
    lib.mj_deleteModel.argtypes = [ctypes.c_void_p]


def _raw_sizes(address: int, n: int) -> np.ndarray:
    # mjModel starts with its mjtSize (int64) size fields, in the order of MjModel._size_fields
    return np.ctypeslib.as_array((ctypes.c_int64 * n).from_address(address)).copy()


def _self_check(fast: _FastPaths) -> bool:
    """The library is the bindings' (same callback, same struct layout) and round-trips a model."""
    if fast.time_callback.value is None:
        return False
    lib, n = fast.lib, fast.n_sizes
    spec = mujoco.MjSpec.from_string(_CHECK_XML)
    model = spec.compile()
    expected = np.asarray(model._sizes, dtype=np.int64)
    if len(expected) != n or not np.array_equal(_raw_sizes(model._address, n), expected):
        return False
    raw = lib.mj_compile(spec._address, None)
    if not raw:
        return False
    try:
        if not np.array_equal(_raw_sizes(raw, n), expected):
            return False
        wrapped = mujoco.MjModel._from_model_ptr(lib.mj_copyModel(None, raw))
    finally:
        lib.mj_deleteModel(raw)
    return isinstance(wrapped, mujoco.MjModel) and np.array_equal(
        np.asarray(wrapped._sizes, dtype=np.int64), expected
    )


def available() -> bool:
    """Whether the fast paths are used (loaded and checked at the first call)."""
    return _fast() is not None


def library_path() -> str | None:
    """The checked MuJoCo shared library (the one the bindings load), or ``None`` without it."""
    fast = _fast()
    return None if fast is None else str(fast.lib._name)


def compile_raw(spec: mujoco.MjSpec) -> int:
    """``mj_compile(spec)``: the address of a new ``mjModel`` the caller owns, or 0 on failure.

    0 without the fast paths too. Free it with :func:`raw_deleter`; read it through a wrapper
    (:func:`copy_raw_into` one, or :func:`wrap_raw_copy`).
    """
    fast = _fast()
    return (fast.lib.mj_compile(spec._address, None) or 0) if fast is not None else 0


def copy_raw_into(model: mujoco.MjModel, src: int) -> None:
    """``mj_copyModel``: overwrite ``model`` (a wrapper of the same sizes) with the ``mjModel`` at ``src``.

    The fast paths must be :func:`available`, as for every function here that takes a raw model.
    """
    _checked().lib.mj_copyModel(model._address, src)


def wrap_raw_copy(src: int) -> mujoco.MjModel:
    """A new ``MjModel`` wrapper that owns a copy (``mj_copyModel``) of the ``mjModel`` at ``src``."""
    return mujoco.MjModel._from_model_ptr(_checked().lib.mj_copyModel(None, src))


def raw_deleter() -> Callable[[int], None]:
    """``mj_deleteModel``, which frees a model made by :func:`compile_raw`.

    The C function itself, so that a finalizer can hold it while the interpreter shuts down.
    """
    return _checked().lib.mj_deleteModel


def raw_sizes(raw: int) -> bytes:
    """:func:`sizes` of the ``mjModel`` at address ``raw``."""
    return _raw_sizes(raw, _checked().n_sizes).tobytes()


def _checked() -> _FastPaths:
    fast = _fast()
    if fast is None:
        raise RuntimeError(
            "MuJoCo's C fast paths are not available; check rem2d_mj._libmujoco.available() first"
        )
    return fast


def sizes(model: mujoco.MjModel) -> bytes | None:
    """A key equal for two models exactly when all their size fields are equal.

    ``None`` without the fast paths: then no wrapper or ``MjData`` is shared between models.
    """
    if _fast() is None:
        return None
    return np.asarray(model._sizes, dtype=np.int64).tobytes()


@contextmanager
def timers_off() -> Iterator[None]:
    """Inside the block, MuJoCo skips its profiling timers (``data.timer`` stays as it was).

    Without the fast paths the timers stay on (the same physics, a little slower).
    """
    fast = _fast()
    if fast is None:
        yield
        return
    callback = fast.time_callback
    saved = callback.value
    callback.value = None
    try:
        yield
    finally:
        callback.value = saved


def compile_into(
    spec: mujoco.MjSpec, pool: OrderedDict[bytes, mujoco.MjModel], capacity: int | None = None
) -> mujoco.MjModel:
    """Compile ``spec``, reusing the wrapper in ``pool`` (keyed by :func:`sizes`) of the same sizes.

    A reused wrapper is overwritten in place, so a model returned here is only valid until the
    next call with the same pool; a new one is added to ``pool``. The pool is kept in least
    recently used order and, with ``capacity``, to at most that many wrappers. Compile errors
    are raised by ``spec.compile()``, exactly as without the fast path; without it every call
    returns a new model and ``pool`` is left alone.
    """
    fast = _fast()
    raw = fast.lib.mj_compile(spec._address, None) if fast is not None else None
    if fast is None or not raw:
        model = spec.compile()  # without the fast path; or raises the bindings' error for this spec
        key = sizes(model)
        if key is None:
            return model
    else:
        # raw came from the fast path
        try:
            key = _raw_sizes(raw, fast.n_sizes).tobytes()
            model = pool.get(key)
            if model is None:
                model = mujoco.MjModel._from_model_ptr(raw)
                raw = None  # the wrapper owns it now
            else:
                fast.lib.mj_copyModel(model._address, raw)
        finally:
            if raw is not None:
                fast.lib.mj_deleteModel(raw)
    pool[key] = model
    pool.move_to_end(key)
    while capacity is not None and len(pool) > capacity:
        pool.popitem(last=False)
    return model


@lru_cache(maxsize=1)
def fix_mmap_threshold() -> bool:
    """On glibc, keep serving blocks of 128 KB and more by ``mmap`` (so freeing returns them).

    glibc raises its mmap threshold after the first large block is freed, after which the
    0.6 MB ``MjData`` buffers that the evaluator's pool drops and makes again come from the heap,
    which then fragments: a worker's memory grew by about 2 KB per evaluation for as long as it
    ran. With the threshold fixed it stays flat (``scripts/memory_check.py``). Elsewhere, a no-op.
    Returns whether the threshold was set (once per process).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None)
        return bool(libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD))
    except (OSError, AttributeError):
        return False
