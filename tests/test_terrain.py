"""The course: the legacy generator reproduces the original's seed-4 terrain."""

from __future__ import annotations

import numpy as np
import pytest

from rem2d_mj.errors import ConfigError
from rem2d_mj.terrain import HEIGHT, N_POINTS, STEP, TerrainConfig, generate_terrain

# reference §4.3: the seed-4 heights every 10 points (2 decimals) and the held indices
SEED4 = {0: 5.00, 10: 5.00, 20: 5.00, 30: 5.09, 40: 4.76, 50: 4.21, 60: 4.72, 70: 4.75, 80: 6.44, 90: 6.03,
         100: 7.71, 110: 6.87, 120: 6.69, 130: 6.61, 140: 8.22, 150: 6.91, 160: 7.44, 170: 10.48, 180: 10.24,
         190: 13.53, 199: 15.47}
SEED4_FLAT = (20, 25, 32, 37, 43, 50, 57, 66, 71, 77, 86, 95, 104, 109, 118, 126, 134, 141, 146, 152, 160,
              165, 173, 179, 188, 193)


def test_legacy_seed4_matches_the_original() -> None:
    t = generate_terrain(TerrainConfig(seed=4, mode="legacy"))
    for i, z in SEED4.items():
        assert round(float(t.z[i]), 2) == pytest.approx(z), i
    assert t.flat_indices == SEED4_FLAT
    assert round(float(t.z.max()), 2) == 15.99 and int(t.z.argmax()) == 197
    assert round(float(t.z[21]), 3) == 5.043
    assert len(t.x) == N_POINTS and t.length == pytest.approx(199 * STEP)
    assert np.all(t.z[:21] == HEIGHT)


def test_roughness_grows_with_distance() -> None:
    dz = np.abs(np.diff(generate_terrain().z))
    assert dz[21:60].mean() < dz[100:150].mean() < dz[150:].mean()


def test_modes_seeds_and_roughness() -> None:
    legacy = generate_terrain(TerrainConfig(seed=4)).z
    assert not np.array_equal(legacy, generate_terrain(TerrainConfig(seed=5)).z)
    assert not np.array_equal(legacy, generate_terrain(TerrainConfig(seed=4, mode="modern")).z)
    assert np.array_equal(generate_terrain(TerrainConfig(seed=7, mode="modern")).z,
                          generate_terrain(TerrainConfig(seed=7, mode="modern")).z)
    flat = generate_terrain(TerrainConfig(roughness=0.0)).z
    assert np.allclose(flat, HEIGHT)
    smooth = np.abs(np.diff(generate_terrain(TerrainConfig(roughness=0.5)).z)).mean()
    assert smooth < np.abs(np.diff(legacy)).mean()


def test_height_at_and_bad_configs() -> None:
    t = generate_terrain()
    assert t.height_at(5.0) == HEIGHT
    assert np.isnan(t.height_at(-0.1)) and np.isnan(t.height_at(t.length + 0.1))
    with pytest.raises(ConfigError, match="mode"):
        TerrainConfig(mode="new")
    with pytest.raises(ConfigError, match="seed"):
        TerrainConfig(seed=-1)
