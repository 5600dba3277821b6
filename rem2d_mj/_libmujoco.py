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
  compiled models without a wrapper (:func:`compile_raw`, :func:`copy_raw`, :func:`raw_deleter`)
  for :mod:`rem2d_mj._model_cache`.

Both go through :mod:`ctypes` to the shared library the bindings themselves load, and both check
at first use that it behaves as expected (the size fields are where the bindings say they are; the
callback is set). When the library cannot be found or a check fails, :data:`AVAILABLE` is false and
callers use the plain bindings, with identical results.
"""

from __future__ import annotations

import ctypes
import glob
import os
from collections import OrderedDict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import lru_cache

import mujoco
import numpy as np

__all__ = [
    "AVAILABLE",
    "compile_into",
    "compile_raw",
    "copy_raw",
    "raw_deleter",
    "raw_sizes",
    "sizes",
    "timers_off",
]


@lru_cache(maxsize=1)
def _library() -> ctypes.CDLL | None:
    folder = os.path.dirname(mujoco.__file__)
    candidates = sorted(glob.glob(os.path.join(folder, "libmujoco.so*")))
    candidates += sorted(glob.glob(os.path.join(folder, "libmujoco*.dylib")))
    candidates += sorted(glob.glob(os.path.join(folder, "mujoco.dll")))
    for path in candidates:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        lib.mj_compile.restype = ctypes.c_void_p
        lib.mj_compile.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.mj_copyModel.restype = ctypes.c_void_p
        lib.mj_copyModel.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.mj_deleteModel.restype = None
        lib.mj_deleteModel.argtypes = [ctypes.c_void_p]
        if _self_check(lib):
            return lib
    return None


def _raw_sizes(address: int, n: int) -> np.ndarray:
    # mjModel starts with its mjtSize (int64) size fields, in the order of MjModel._size_fields
    return np.ctypeslib.as_array((ctypes.c_int64 * n).from_address(address)).copy()


def _self_check(lib: ctypes.CDLL) -> bool:
    """The library is the bindings' (same callback, same struct layout) and round-trips a model."""
    if ctypes.c_void_p.in_dll(lib, "mjcb_time").value is None:
        return False
    spec = mujoco.MjSpec.from_string(
        '<mujoco><worldbody><body><joint/><geom size=".1 .2" type="capsule"/></body></worldbody></mujoco>'
    )
    model = spec.compile()
    if not np.array_equal(_raw_sizes(model._address, _N_SIZES), model._sizes):
        return False
    raw = lib.mj_compile(spec._address, None)
    if not raw:
        return False
    try:
        same = np.array_equal(_raw_sizes(raw, _N_SIZES), model._sizes)
    finally:
        lib.mj_deleteModel(raw)
    return same


_N_SIZES = len(mujoco.MjModel._size_fields)
AVAILABLE: bool = _library() is not None


def compile_raw(spec: mujoco.MjSpec) -> int:
    """``mj_compile(spec)``: the address of a new ``mjModel`` the caller owns, or 0 on failure.

    Free it with :func:`raw_deleter`; read it through a wrapper (:func:`copy_raw` into one).
    """
    lib = _library()
    return (lib.mj_compile(spec._address, None) or 0) if lib is not None else 0


def copy_raw(dest: int | None, src: int) -> int:
    """``mj_copyModel(dest, src)``: copy the ``mjModel`` at ``src`` into one of its sizes.

    With ``dest`` ``None`` a new model is made (owned by the caller, or handed to a wrapper with
    ``mujoco.MjModel._from_model_ptr``); returns the address of the copy.
    """
    lib = _library()
    assert lib is not None, "copy_raw needs the fast path (AVAILABLE)"
    return lib.mj_copyModel(dest, src)


def raw_deleter() -> Callable[[int], None]:
    """``mj_deleteModel``, which frees a model made by :func:`compile_raw` or :func:`copy_raw`.

    The C function itself, so that a finalizer can hold it while the interpreter shuts down.
    """
    lib = _library()
    assert lib is not None, "raw_deleter needs the fast path (AVAILABLE)"
    return lib.mj_deleteModel


def raw_sizes(raw: int) -> bytes:
    """:func:`sizes` of the ``mjModel`` at address ``raw``."""
    return _raw_sizes(raw, _N_SIZES).tobytes()


def sizes(model: mujoco.MjModel) -> bytes:
    """A key equal for two models exactly when all their size fields are equal."""
    return np.asarray(model._sizes, dtype=np.int64).tobytes()


@lru_cache(maxsize=1)
def _time_callback() -> ctypes.c_void_p | None:
    lib = _library()
    return None if lib is None else ctypes.c_void_p.in_dll(lib, "mjcb_time")


@contextmanager
def timers_off() -> Iterator[None]:
    """Inside the block, MuJoCo skips its profiling timers (``data.timer`` stays as it was)."""
    callback = _time_callback()
    if callback is None:
        yield
        return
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
    are raised by ``spec.compile()``, exactly as without the fast path.
    """
    lib = _library()
    raw = lib.mj_compile(spec._address, None) if lib is not None else None
    if not raw:
        model = spec.compile()  # without the fast path; or raises the bindings' error for this spec
        key = sizes(model)
    else:
        assert lib is not None  # raw came from it
        try:
            key = _raw_sizes(raw, _N_SIZES).tobytes()
            model = pool.get(key)
            if model is None:
                model = mujoco.MjModel._from_model_ptr(raw)
                raw = None  # the wrapper owns it now
            else:
                lib.mj_copyModel(model._address, raw)
        finally:
            if raw is not None:
                lib.mj_deleteModel(raw)
    pool[key] = model
    pool.move_to_end(key)
    while capacity is not None and len(pool) > capacity:
        pool.popitem(last=False)
    return model
