"""The model cache changes nothing but speed: a re-parametrised model is the compiled model.

Each check makes the cache *hit*: it first compiles another creature of the same structure (the
same expressed indices, parents and shapes, other sizes, angles and materials), then asks for
the creature itself, and compares with a fresh compile: the saved model bytes, or the whole
evaluation result (``==`` on every float).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
from functools import lru_cache

import mujoco
import numpy as np
import pytest

from rem2d_mj import _c_loop, _libmujoco, _model_cache
from rem2d_mj._model_cache import ModelCache, structure
from rem2d_mj.blueprint import Blueprint
from rem2d_mj.encodings import ENCODING_NAMES, MutationRates, get_encoding
from rem2d_mj.evaluation import Evaluator, evaluate
from rem2d_mj.evolution.presets import TABLE1
from rem2d_mj.mjcf import build_spec
from rem2d_mj.modules import (
    DISC_ANGLE_RANGE,
    DISC_RADIUS_RANGE,
    RECT_ANGLE_RANGE,
    RECT_SIZE_RANGE,
    Disc,
    Rectangle,
)
from rem2d_mj.morphology import place
from rem2d_mj.terrain import TerrainConfig
from tests.strategies import random_blueprint
from tests.test_fidelity import ELITES, RECORDED_WITH

pytestmark = pytest.mark.skipif(not _libmujoco.available(), reason="the model cache needs MuJoCo's C library")


def _saved(model: mujoco.MjModel) -> bytes:
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()


def _variant(blueprint: Blueprint, rng: np.random.Generator, tries: int = 10) -> Blueprint | None:
    """Another blueprint of the same structure: other module sizes, angles and templates.

    Tries new values drawn from the whole ranges, then small changes (0.1-1 %, which keep the
    culling of creatures built close to the ground); ``None`` if neither keeps the structure.
    """
    key = structure(place(blueprint))
    for scale in (None, 0.01, 0.001):
        for _ in range(tries):
            nodes = []
            for node in blueprint.nodes:
                module = node.module
                if scale is None and isinstance(module, Rectangle):
                    ranges = (RECT_SIZE_RANGE, RECT_SIZE_RANGE, RECT_ANGLE_RANGE)
                    module = Rectangle(*(rng.uniform(*r) for r in ranges))
                elif scale is None:
                    module = Disc(rng.uniform(*DISC_RADIUS_RANGE), rng.uniform(*DISC_ANGLE_RANGE))
                else:
                    factor = {f: 1 + rng.uniform(-scale, scale) for f in module.__slots__}
                    changed = {f: getattr(module, f) * factor[f] for f in module.__slots__}
                    module = type(module)(**changed).clipped()
                template = node.template if rng.random() < 0.5 else int(rng.integers(0, 8))
                nodes.append(dataclasses.replace(node, module=module, template=template))
            variant = dataclasses.replace(blueprint, nodes=tuple(nodes))
            if structure(place(variant)) == key:
                return variant
    return None


class _Data:
    """The ``data_for`` an Evaluator gives the cache: one reset MjData per model signature."""

    def __init__(self) -> None:
        self.pool: dict[int, mujoco.MjData] = {}

    def __call__(self, model: mujoco.MjModel) -> mujoco.MjData:
        data = self.pool.get(model.signature)
        if data is None:
            data = self.pool[model.signature] = mujoco.MjData(model)
        mujoco.mj_resetData(model, data)
        return data


@pytest.fixture(params=["python", "c"])
def native(request: pytest.FixtureRequest) -> _model_cache.NativeLibrary | None:
    """The re-parametrisation's two paths: the bindings and numpy, or ``_reparametrise.c``."""
    if request.param == "python":
        return None
    if _c_loop.library() is None:
        pytest.skip("the C library is not available (no compiler?)")
    return _c_loop.library


def test_a_reparametrised_model_is_the_compiled_model_byte_for_byte(native) -> None:
    rng = np.random.default_rng(20)
    cache, data_for = ModelCache(TerrainConfig(), None, native=native), _Data()
    checked = 0
    for _ in range(40):
        blueprint = random_blueprint(rng)
        for _ in range(3):
            variant = _variant(blueprint, rng)
            if variant is None:
                break
            cache.model(place(variant), data_for)
            model, _ = cache.model(place(blueprint), data_for)
            assert _saved(model) == _saved(build_spec(place(blueprint)).compile())
            checked += 1
    assert checked >= 60 and cache.is_reusing
    assert cache.hits >= checked


def test_timestep_and_terrain_carry_over(native) -> None:
    rng = np.random.default_rng(21)
    terrain = TerrainConfig(seed=9, mode="modern")
    _hit_each_as_compiled(ModelCache(terrain, 0.005, native=native), rng, 10, terrain, 0.005)


def _hit_each_as_compiled(
    cache: ModelCache, rng: np.random.Generator, n: int, terrain: TerrainConfig, timestep: float | None
) -> None:
    """``n`` random creatures, each through a hit (a variant of its structure compiled first):
    byte for byte the model a fresh compile gives."""
    data_for = _Data()
    for _ in range(n):
        blueprint = random_blueprint(rng)
        variant = _variant(blueprint, rng)
        if variant is None:
            continue
        cache.model(place(variant), data_for)
        model, _ = cache.model(place(blueprint), data_for)
        assert _saved(model) == _saved(build_spec(place(blueprint), terrain, timestep=timestep).compile())


@pytest.mark.parametrize("encoding", ENCODING_NAMES)
def test_every_encoding_evaluates_exactly_as_compiled(encoding: str) -> None:
    rng = np.random.default_rng(22)
    enc = get_encoding(encoding)
    preset = TABLE1[encoding]
    rates = MutationRates(preset.controller_rate, preset.morphology_rate, preset.sigma)
    reusing = Evaluator()
    hits = 0
    for _ in range(12):
        genome = enc.random_genome(rng)
        for _ in range(3):
            genome = enc.mutate(genome, rates, rng)
        blueprint = enc.develop(genome)
        variant = _variant(blueprint, rng)
        if variant is not None:
            reusing(variant)
            hits += 1
        assert reusing(blueprint) == evaluate(blueprint)
    assert reusing.model_cache.hits >= hits > 6


@lru_cache(maxsize=1)
def _elites() -> list[dict]:
    return [json.loads(line) for line in ELITES.read_text().splitlines() if line.strip()]


def test_the_shipped_elites_score_as_compiled_through_the_cache() -> None:
    rows = _elites()
    rng = np.random.default_rng(23)
    evaluator = Evaluator()
    cache = evaluator.model_cache
    fits = []
    for row in rows:
        blueprint = Blueprint.from_dict(row["blueprint"])
        variant = _variant(blueprint, rng)
        assert variant is not None
        cache.model(place(variant), evaluator.data_for)  # compiled, not simulated
        hits = cache.hits
        fits.append(evaluator(blueprint).fitness)
        assert cache.hits == hits + 1
    if mujoco.__version__ == RECORDED_WITH:
        assert fits == [r["rem2d_mj"] for r in rows]
    sample = rows[::16]
    assert fits[::16] == [evaluate(Blueprint.from_dict(r["blueprint"])).fitness for r in sample]


def test_a_structure_compiled_again_after_eviction_is_fresh(native) -> None:
    rng = np.random.default_rng(24)
    cache, data_for = ModelCache(TerrainConfig(), None, capacity=1, native=native), _Data()
    first = random_blueprint(rng, max_modules=5)
    variant = _variant(first, rng)
    assert variant is not None
    others = [random_blueprint(rng, max_modules=5) for _ in range(3)]
    for blueprint in (first, variant, *others, first):  # variant: a hit; first again: evicted, a miss
        model, _ = cache.model(place(blueprint), data_for)
        assert _saved(model) == _saved(build_spec(place(blueprint)).compile())


def test_a_failed_self_check_turns_reuse_off(monkeypatch: pytest.MonkeyPatch, native) -> None:
    if native is None:  # the Python path's statistics, one bit off
        real = _model_cache._set_statistics

        def rounded_differently(model, *args):
            real(model, *args)
            model.stat.meanmass = np.nextafter(model.stat.meanmass, np.inf)

        monkeypatch.setattr(_model_cache, "_set_statistics", rounded_differently)
    else:  # the C path's result, one bit off
        real_native = ModelCache._native_reparametrise

        def native_rounding_differently(self):
            function = real_native(self)

            def call(model_address, *args):
                failed = function(model_address, *args)
                model = self._wrappers[next(reversed(self._wrappers))]  # the wrapper just written
                model.stat.meanmass = np.nextafter(model.stat.meanmass, np.inf)
                return failed

            return call

        monkeypatch.setattr(ModelCache, "_native_reparametrise", native_rounding_differently)
    rng = np.random.default_rng(25)
    with _c_loop.disabled() if native is None else contextlib.nullcontext():
        evaluator = Evaluator()
        blueprints = [random_blueprint(rng, max_modules=6) for _ in range(4)]
        results = [evaluator(b) for b in blueprints + blueprints]
    assert not evaluator.model_cache.is_reusing and evaluator.model_cache.hits == 0
    assert results == [evaluate(b) for b in blueprints + blueprints]


def test_an_error_in_the_c_path_hands_over_to_the_python_path(monkeypatch: pytest.MonkeyPatch) -> None:
    """Where ``rem2d_reparametrise`` reports a MuJoCo error (its values written), the bindings'
    path takes over: it derives the same model, or raises the error as ``mujoco.FatalError``."""
    if _c_loop.library() is None:
        pytest.skip("the C library is not available (no compiler?)")
    real_native = ModelCache._native_reparametrise
    calls = []

    def failing(self):
        function = real_native(self)

        def call(*args):
            calls.append(function(*args))
            return 1

        return call

    monkeypatch.setattr(ModelCache, "_native_reparametrise", failing)
    rng = np.random.default_rng(29)
    cache = ModelCache(TerrainConfig(), None, native=_c_loop.library)
    _hit_each_as_compiled(cache, rng, 6, TerrainConfig(), None)
    assert calls and not any(calls) and cache.is_reusing


def test_the_shipped_elites_score_the_same_through_both_paths() -> None:
    """A sample of the shipped elites through a cache hit on each path: the same results."""
    if _c_loop.library() is None:
        pytest.skip("the C library is not available (no compiler?)")
    rows = _elites()[::8]
    rng = np.random.default_rng(28)
    variants = [_variant(Blueprint.from_dict(r["blueprint"]), rng) for r in rows]
    results = []
    for path in ("c", "python"):
        with _c_loop.disabled() if path == "python" else contextlib.nullcontext():
            evaluator = Evaluator()
            out = []
            for row, variant in zip(rows, variants, strict=True):
                assert variant is not None
                evaluator.model_cache.model(place(variant), evaluator.data_for)
                out.append(evaluator(Blueprint.from_dict(row["blueprint"])))
            assert evaluator.model_cache.hits >= len(rows)  # every creature a hit (and some variants)
            results.append(out)
    assert results[0] == results[1]


def test_reuse_can_be_turned_off() -> None:
    assert Evaluator(reuse_models=False).model_cache is None
    rng = np.random.default_rng(26)
    blueprints = [random_blueprint(rng) for _ in range(5)]
    assert [Evaluator(reuse_models=False)(b) for b in blueprints] == [Evaluator()(b) for b in blueprints]


def test_a_pooled_data_of_other_structure_is_reset_to_the_models_own() -> None:
    rng = np.random.default_rng(27)
    evaluator = Evaluator(reuse_models=False)
    models: dict[bytes, int] = {}
    for _ in range(200):  # two random creatures whose models have the same sizes, other structures
        blueprint = random_blueprint(rng, max_modules=4)
        model = build_spec(place(blueprint)).compile()
        key = _libmujoco.sizes(model)
        if models.get(key, model.signature) != model.signature:
            break
        models[key] = model.signature
        evaluator(blueprint)
    else:
        pytest.skip("no two structures of the same sizes")
    data = evaluator.data_for(model)
    fresh = mujoco.MjData(model)
    assert data.signature == fresh.signature == model.signature
    for field in ("qpos", "qvel", "act", "qacc_warmstart", "userdata", "mocap_pos", "mocap_quat", "ctrl"):
        np.testing.assert_array_equal(getattr(data, field), getattr(fresh, field))
    assert data.time == fresh.time == 0.0
