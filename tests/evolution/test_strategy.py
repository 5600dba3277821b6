"""Optimisers compose: the skeleton knows only the strategy protocol, the strategies only the context."""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

import rem2d_mj.evolution
from rem2d_mj.config import RunConfig
from rem2d_mj.errors import StoreError
from rem2d_mj.evolution import evolve
from rem2d_mj.evolution.driver import make_strategy
from rem2d_mj.evolution.run import Run
from rem2d_mj.evolution.strategy import Strategy
from rem2d_mj.parallel import make_backend
from rem2d_mj.store import RunStore, read_checkpoint

EVOLUTION = Path(rem2d_mj.evolution.__file__).parent
STRATEGIES = ("loop", "map_elites")
# module -> the rem2d_mj.evolution modules it may import (the skeleton below the strategies' chooser)
ALLOWED = {
    "toolbox": set(),
    "strategy": {"toolbox"},
    "loop": {"presets", "strategy", "toolbox"},
    "map_elites": {"strategy", "toolbox"},
    "run": {"_worker", "presets", "strategy", "toolbox"},
    "driver": {"loop", "map_elites", "run", "strategy"},
    "sweep": {"driver", "presets"},
}


def _evolution_imports(module: str) -> set[str]:
    tree = ast.parse((EVOLUTION / f"{module}.py").read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    prefix = "rem2d_mj.evolution."
    return {name.removeprefix(prefix).split(".")[0] for name in names if name.startswith(prefix)}


@pytest.mark.parametrize("module", sorted(ALLOWED))
def test_the_skeleton_and_the_strategies_import_only_downwards(module: str) -> None:
    assert _evolution_imports(module) <= ALLOWED[module], module


def _config(algorithm: str) -> RunConfig:
    return RunConfig(encoding="direct", seed=2).replace(
        ea={"population": 4, "generations": 2}, evaluation={"backend": "serial"},
        simulation={"max_steps": 200}, qd={"algorithm": algorithm},
    )


@pytest.mark.parametrize("algorithm", ["ea", "map-elites"])
def test_each_strategy_has_the_protocol(algorithm: str) -> None:
    if algorithm == "map-elites" and importlib.util.find_spec("ribs") is None:
        pytest.skip("pyribs not installed")
    strategy = make_strategy(_config(algorithm))
    assert strategy.algorithm == algorithm
    for name in ("population", "ask", "tell", "write", "state", "restore", "truncate"):
        assert hasattr(strategy, name) and name in Strategy.__dict__, name


def test_a_checkpoint_resumes_only_with_its_own_algorithm(tmp_path: Path) -> None:
    pytest.importorskip("ribs")
    evolve(_config("ea"), tmp_path / "run")
    state = read_checkpoint(tmp_path / "run")
    assert state is not None and "algorithm" not in state  # EA checkpoints as before MAP-Elites
    config = _config("map-elites")
    with RunStore.open(tmp_path / "run") as store, make_backend("serial") as backend:
        run = Run(config, store, backend, make_strategy(config), None)
        with pytest.raises(
            StoreError, match=r"a checkpoint of \[qd\] algorithm 'ea'; this run's is 'map-elites'"
        ):
            run.restore(state)
