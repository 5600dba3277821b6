"""The evaluation's control-step loop in C, built on first use; the Python loop where it cannot be.

Per control step an evaluation drives the motors, takes the physics step with the impact rule and
applies the episode's rules: a dozen calls through MuJoCo's Python bindings and some numpy, about
a third of what MuJoCo itself spends on a random creature's step. ``_episode_loop.c`` does the same
operations in the same order on the same doubles, so the results are identical bit for bit; it is
used by :func:`rem2d_mj.simulation.simulate` for open-loop creatures without a step hook (the
evaluations), and everything else (feedback controllers, rendering, the gymnasium environment)
keeps the Python loop. The same library holds the model cache's re-parametrisation
(``_reparametrise.c``: a creature's values written into a compiled model of its structure,
``mj_setConst``, the model statistics and the reset in one call, bound by
:mod:`rem2d_mj._model_cache` through :func:`library`).

The library is compiled at the first use in a process, with the C compiler ``$CC`` (default
``cc``), against the headers that the installed ``mujoco`` wheel ships and the shared library its
bindings load (found by :mod:`rem2d_mj._libmujoco`), into ``$REM2D_MJ_CACHE`` (default
``~/.cache/rem2d_mj``; a temporary folder if that cannot be written), named by a hash of the
source, the MuJoCo version and the library, and written atomically; later processes load it.
Its first episode in each process is also run by the Python loop on a copy of the state, and
both must agree in every number (the root's x at every step, the episode's end, the final state)
before it is used for the rest of the process (:func:`loop`). Without a compiler, without the
fast paths of :mod:`rem2d_mj._libmujoco`, on a failed build or a failed check, or with
``REM2D_MJ_C_LOOP=0``, evaluations use the Python loop, with the same results; the reason is
logged at debug level (a failed check as a warning).
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from rem2d_mj import _libmujoco
from rem2d_mj.controller import (
    AMPLITUDE_RANGE,
    CONTROL_DT,
    FREQUENCY_RANGE,
    OFFSET_RANGE,
    PHASE_RANGE,
    sine_targets_of,
)

__all__ = ["CLoop", "disabled", "library", "loop"]

FLAGS = ("", "bad_state", "exploded", "fatal_error")  # the C loop's flag codes, by index
# built into one library: the loop, and the model cache's re-parametrisation (rem2d_mj._model_cache)
SOURCES = ("_episode_loop.c", "_reparametrise.c")
_CFLAGS = ("-O2", "-std=c11", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared")
_P = ctypes.c_void_p

log = logging.getLogger(__name__)


class LoopSetup(ctypes.Structure):
    """``rem2d_loop_setup`` of ``_episode_loop.c``."""

    _fields_ = [
        ("nu", ctypes.c_int), ("nstep", ctypes.c_int), ("substeps", ctypes.c_int), ("flight", ctypes.c_int),
        ("skip", ctypes.c_int), ("euler", ctypes.c_int), ("state_sig", ctypes.c_int),
        ("x_adr", ctypes.c_int), ("max_steps", ctypes.c_int), ("check_every", ctypes.c_int),
        ("nwarnings", ctypes.c_int), ("warnings", _P), ("hinge_qpos", _P), ("clock_dof", _P),
        ("state", _P), ("gain", ctypes.c_double), ("depth", ctypes.c_double), ("skin", ctypes.c_double),
        ("x0", ctypes.c_double), ("wall_speed", ctypes.c_double), ("bonus_x", ctypes.c_double),
        ("max_speed", ctypes.c_double), ("max_root_jump", ctypes.c_double),
        ("momentum", ctypes.c_int), ("root_body", ctypes.c_int), ("root_hinge", ctypes.c_int),
        ("nbodies", ctypes.c_int), ("root_dofs", _P), ("bodies", _P),
    ]


class LoopState(ctypes.Structure):
    """``rem2d_loop_state`` of ``_episode_loop.c``."""

    _fields_ = [
        ("step", ctypes.c_int), ("flag", ctypes.c_int), ("caught", ctypes.c_int),
        ("over", ctypes.c_int), ("truncated", ctypes.c_int), ("impacts", ctypes.c_int),
        ("flights", ctypes.c_int), ("x", ctypes.c_double), ("wall_x", ctypes.c_double),
        ("last_time", ctypes.c_double),
    ]


class CLoop:
    """The loaded library: :meth:`run_chunk` runs control steps of one episode.

    Attributes:
        path: the shared library.
        library: the loaded library (its other functions are bound by the modules that use them:
            ``rem2d_reparametrise`` by :mod:`rem2d_mj._model_cache`).
        checked: whether an episode has been run both ways in this process and agreed.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        lib = ctypes.CDLL(str(path))
        run = lib.rem2d_loop_run
        run.argtypes = [_P, _P, ctypes.POINTER(LoopSetup), ctypes.POINTER(LoopState), _P, ctypes.c_int, _P]
        run.restype = ctypes.c_int
        self._run = run
        sine = lib.rem2d_sine_targets
        sine.argtypes = [_P, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_double, _P]
        sine.restype = None
        self._sine = sine
        self.library = lib
        self.checked = False
        self.sine_in_c = self._sine_agrees()

    def sine_targets(self, params: np.ndarray, n_steps: int, *, start: int = 1) -> np.ndarray:
        """:func:`rem2d_mj.controller.sine_targets_of` (``params``: C-contiguous doubles, one
        ``(amplitude, phase, frequency, offset)`` row per joint) in C: the same bytes where
        ``sine_in_c`` (numpy's and the C library's sine agree here), else numpy's."""
        if not self.sine_in_c:
            return sine_targets_of(params, n_steps, start=start)
        out = np.empty((n_steps, len(params)))
        self._sine(params.ctypes.data, len(params), start, n_steps, CONTROL_DT, out.ctypes.data)
        return out

    def _sine_agrees(self) -> bool:
        """Whether the C targets are numpy's, byte for byte, on 19 joints' worth of parameters
        across their ranges and a whole episode's steps (numpy may have a sine of its own)."""
        rng = np.random.default_rng(0)
        params = np.column_stack([
            rng.uniform(*AMPLITUDE_RANGE, 19), rng.uniform(*PHASE_RANGE, 19),
            rng.uniform(*FREQUENCY_RANGE, 19), rng.uniform(*OFFSET_RANGE, 19),
        ])
        params[0] = (AMPLITUDE_RANGE[1], PHASE_RANGE[1], FREQUENCY_RANGE[1], OFFSET_RANGE[1])
        params[1] = (AMPLITUDE_RANGE[1], PHASE_RANGE[0], FREQUENCY_RANGE[0], OFFSET_RANGE[0])
        for start, n in ((1, 1_000), (9_001, 1_000)):
            out = np.empty((n, len(params)))
            self._sine(params.ctypes.data, len(params), start, n, CONTROL_DT, out.ctypes.data)
            if out.tobytes() != sine_targets_of(params, n, start=start).tobytes():
                log.debug("C sine targets off: the C library's sine differs from numpy's")
                return False
        return True

    def run_chunk(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        setup: LoopSetup,
        state: LoopState,
        targets: np.ndarray,
        xs: np.ndarray,
    ) -> bool:
        """The control steps of ``targets`` (C-contiguous doubles, one row per step) from
        ``state.step + 1`` on; whether the episode ended. ``xs`` (doubles) gets the root's x."""
        return bool(
            self._run(
                model._address, data._address, ctypes.byref(setup), ctypes.byref(state),
                targets.ctypes.data, len(targets), xs.ctypes.data,
            )
        )


_loop: CLoop | None = None
_tried = False
_disabled = 0


def loop() -> CLoop | None:
    """The C loop, built or loaded at the first call; ``None`` where the Python loop is used."""
    global _loop, _tried
    if _disabled or not _libmujoco.available():  # (the fast paths' check is cached; tests redo it)
        return None
    if not _tried:
        _tried = True
        _loop = _load()
    return _loop


def library() -> ctypes.CDLL | None:
    """The loaded C library (:func:`loop`'s), or ``None`` where the Python paths are used."""
    fast = loop()
    return None if fast is None else fast.library


def disable(reason: str) -> None:
    """Use the Python loop for the rest of the process (a failed check), with a warning."""
    global _loop
    _loop = None
    log.warning("rem2d-mj's C loop is off for this process: %s", reason)


@contextmanager
def disabled() -> Iterator[None]:
    """Inside the block evaluations use the Python loop (for comparisons and tests)."""
    global _disabled
    _disabled += 1
    try:
        yield
    finally:
        _disabled -= 1


def _load() -> CLoop | None:
    if os.environ.get("REM2D_MJ_C_LOOP", "1") == "0":
        log.debug("C loop off: REM2D_MJ_C_LOOP=0")
        return None
    library = _libmujoco.library_path()
    if library is None:
        log.debug("C loop off: MuJoCo's C fast paths are not available")
        return None
    compiler = shutil.which(os.environ.get("CC", "cc"))
    if compiler is None:
        log.debug("C loop off: no C compiler (%s)", os.environ.get("CC", "cc"))
        return None
    sources = {name: resources.files("rem2d_mj").joinpath(name).read_bytes() for name in SOURCES}
    include = Path(mujoco.__file__).parent / "include"
    key = hashlib.sha256(
        b"\0".join([*sources.values(), mujoco.__version__.encode(), library.encode(),
                    " ".join(_CFLAGS).encode(), sys.platform.encode(), compiler.encode()])
    ).hexdigest()[:20]
    for folder in _cache_folders():
        path = folder / f"episode_loop-{key}.so"
        try:
            if not path.exists():
                _build(compiler, sources, include, library, path)
            return CLoop(path)
        except (OSError, subprocess.SubprocessError) as exc:
            log.debug("C loop: %s failed (%s: %s)", path, type(exc).__name__, exc)
    return None


def _cache_folders() -> list[Path]:
    configured = os.environ.get("REM2D_MJ_CACHE")
    home = Path(configured) if configured else Path.home() / ".cache" / "rem2d_mj"
    return [home, Path(tempfile.gettempdir()) / f"rem2d_mj-{os.getuid() if hasattr(os, 'getuid') else 0}"]


def _build(compiler: str, sources: dict[str, bytes], include: Path, library: str, path: Path) -> None:
    """Compile the sources into one library at ``path``, atomically (a build beside it, then renamed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent) as work:
        c_files = []
        for name, source in sources.items():
            c_files.append(Path(work) / name)
            c_files[-1].write_bytes(source)
        built = Path(work) / path.name
        command = [compiler, *_CFLAGS, "-I", str(include), *map(str, c_files), "-o", str(built), library,
                   "-lm", f"-Wl,-rpath,{Path(library).parent}"]
        subprocess.run(command, check=True, capture_output=True, timeout=120)
        os.replace(built, path)
