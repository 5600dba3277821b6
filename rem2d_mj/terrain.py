"""The procedurally generated course: a polyline that gets rougher with distance.

The generator is the original's (BipedalWalker's "grass" state machine): ``N_POINTS`` points
``STEP`` metres apart, the first ``STARTPAD + 1`` exactly flat at ``HEIGHT``, a slope that
relaxes towards ``HEIGHT``, uniform noise whose bound grows linearly with the point index, and
one held point every 5–9 points. There is no ground before x = 0 or after the last point.

Two seeding modes:

* ``legacy`` reproduces the original exactly: gym 0.18 seeded a ``numpy.random.RandomState``
  with the 32-bit words of the first 8 bytes of SHA-512 of the decimal seed. Seed 4 is the
  paper's course.
* ``modern`` draws from ``numpy.random.default_rng(seed)`` with the same algorithm.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from rem2d_mj.errors import ConfigError

__all__ = ["HEIGHT", "MAX_SEED", "N_POINTS", "STEP", "Terrain", "TerrainConfig", "generate_terrain"]

N_POINTS = 200  # terrain points
STEP = 14 / 30  # m between points (14 px at SCALE 30)
HEIGHT = 5.0  # m: height of the flat start (600 px / 30 / 4)
STARTPAD = 20  # points before the noise starts
SCALE = 30.0  # px/m: the original drew the slope noise in pixels
NOISE_PER_INDEX = 0.12  # px: bound of the uniform slope noise per point index
SLOPE_DECAY = 0.5  # slope kept from one point to the next
SLOPE_PULL = 0.01  # m: slope added towards HEIGHT per point
FLAT_SPACING = (5, 10)  # held point every randint(5, 10) points (upper bound exclusive)
MODES = ("legacy", "modern")
COLLINEAR_TOLERANCE = 1e-12  # m^2: |cross product| of two segments below which they are one line
MAX_SEED = 2**64 - 1  # every seed is a 64-bit unsigned int (run files store it as JSON and TOML)


@dataclass(frozen=True, slots=True)
class TerrainConfig:
    """Which course to generate.

    Args:
        seed: the terrain seed (the paper: 4).
        mode: ``"legacy"`` (the original's random stream) or ``"modern"`` (numpy Generator).
        roughness: factor on the noise bound (1 = the original).
    """

    seed: int = 4
    mode: str = "legacy"
    roughness: float = 1.0

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= MAX_SEED:
            raise ConfigError(f"config [terrain] seed: expected an int in [0, 2**64 - 1], got {self.seed!r}")
        if self.mode not in MODES:
            raise ConfigError(f"config [terrain] mode: expected one of {', '.join(MODES)}, got {self.mode!r}")
        if isinstance(self.roughness, bool) or not isinstance(self.roughness, (int, float)) or not (
            0 <= self.roughness and math.isfinite(self.roughness)
        ):
            raise ConfigError(f"config [terrain] roughness: expected a number >= 0, got {self.roughness!r}")


@dataclass(frozen=True)
class Terrain:
    """A generated course: point abscissas ``x`` and heights ``z`` (m), read-only arrays."""

    config: TerrainConfig
    x: np.ndarray
    z: np.ndarray
    flat_indices: tuple[int, ...]

    @property
    def length(self) -> float:
        """x of the last point (m); there is no ground beyond it."""
        return float(self.x[-1])

    def corners(self) -> tuple[int, ...]:
        """Indices of the polyline's vertices where its direction changes, both ends included.

        Consecutive segments on one straight line (the flat start, points 0-20) share no corner, so
        the ground between two corners is one straight run.
        """
        x, z = self.x, self.z
        dx, dz = np.diff(x), np.diff(z)
        turn = dx[:-1] * dz[1:] - dz[:-1] * dx[1:]  # cross product of consecutive segments
        inner = np.flatnonzero(np.abs(turn) > COLLINEAR_TOLERANCE) + 1
        return (0, *(int(i) for i in inner), len(x) - 1)

    def height_at(self, x: float) -> float:
        """Ground height at ``x`` (linear between points; ``nan`` outside the course)."""
        if x < self.x[0] or x > self.x[-1]:
            return math.nan
        return float(np.interp(x, self.x, self.z))


def _legacy_state(seed: int) -> np.random.RandomState:
    # gym 0.18: hash_seed -> first 8 bytes of sha512(str(seed)) as little-endian uint32 words,
    # joined into one big integer and split back into 32-bit words (high zero words dropped).
    digest = hashlib.sha512(str(seed % 2**64).encode("utf8")).digest()[:8]
    value = int.from_bytes(digest, "little")
    words = []
    while value > 0:
        value, word = divmod(value, 2**32)
        words.append(word)
    return np.random.RandomState(words or [0])


@lru_cache(maxsize=16)
def generate_terrain(config: TerrainConfig = TerrainConfig()) -> Terrain:
    """Generate the course for ``config`` (cached: the same config always gives the same course)."""
    if config.mode == "legacy":
        state = _legacy_state(config.seed)
        uniform: Callable[..., Any] = state.uniform
        randint: Callable[..., Any] = state.randint
    else:
        gen = np.random.default_rng(config.seed)
        uniform = gen.uniform
        randint = gen.integers
    x = np.arange(N_POINTS, dtype=np.float64) * STEP
    z = np.empty(N_POINTS, dtype=np.float64)
    y, slope, counter, hold = HEIGHT, 0.0, STARTPAD, False
    flats = []
    for i in range(N_POINTS):
        if hold:
            flats.append(i)
        else:
            slope = SLOPE_DECAY * slope + SLOPE_PULL * float(np.sign(HEIGHT - y))
            if i > STARTPAD:
                bound = NOISE_PER_INDEX * i
                slope += config.roughness * float(uniform(-bound, bound)) / SCALE
            y += slope
        hold = False
        z[i] = y
        counter -= 1
        if counter == 0:
            counter = int(randint(*FLAT_SPACING))
            hold = True
    x.setflags(write=False)
    z.setflags(write=False)
    return Terrain(config, x, z, tuple(flats))
