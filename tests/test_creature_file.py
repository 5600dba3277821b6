"""Creature files: the XML is the simulated model exactly, and plain MuJoCo replays the fitness."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
from hypothesis import given, settings

from rem2d_mj.blueprint import Blueprint
from rem2d_mj.cli import main
from rem2d_mj.creature_file import creature_spec, creature_xml, write_creature
from rem2d_mj.encodings import ENCODING_NAMES, MutationRates, get_encoding
from rem2d_mj.evaluation import EvalConfig, Evaluator
from rem2d_mj.simulation import SimConfig
from tests.strategies import blueprints

ROOT = Path(__file__).resolve().parent.parent
REPLAY = ROOT / "docs" / "examples" / "replay_mjcf.py"
ELITES = Path(__file__).with_name("data") / "original_elites.jsonl"


def _arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    out = {}
    for name in dir(model):
        if name.startswith("_"):
            continue
        try:
            value = getattr(model, name)
        except Exception:  # noqa: BLE001 - some attributes are not readable on every model
            continue
        if isinstance(value, np.ndarray):
            out[name] = value
    return out


@settings(max_examples=25, deadline=None)
@given(blueprints(max_modules=12))
def test_the_xml_compiles_to_exactly_the_simulated_model(bp: Blueprint) -> None:
    spec = creature_spec(bp)
    a, b = _arrays(spec.compile()), _arrays(mujoco.MjModel.from_xml_string(creature_xml(bp)))
    assert a.keys() == b.keys()
    for name in a:
        assert a[name].shape == b[name].shape and np.array_equal(a[name], b[name]), name


def test_settings_and_controllers_are_in_the_file() -> None:
    bp = Blueprint.from_dict(json.loads(ELITES.read_text().splitlines()[-1])["blueprint"])
    config = EvalConfig(simulation=SimConfig(timestep=0.005, wall_speed=0.03))
    model = mujoco.MjModel.from_xml_string(creature_xml(bp, config))
    assert model.opt.timestep == 0.005
    assert list(model.numeric("rem2d_episode").data) == [0.02, 1.9, 0.03, 10000.0, 100.0, 5.0]
    controllers = [
        model.numeric(i).name for i in range(model.nnumeric) if model.numeric(i).name.endswith("_controller")
    ]
    assert len(controllers) == model.ntendon > 0  # one sine per motor
    first = model.tendon(0).name.removesuffix("_servo")
    c = bp.nodes[int(first[1:])].controller
    assert list(model.numeric(f"{first}_controller").data) == [c.amplitude, c.phase, c.frequency, c.offset]


def _replayed(paths: list[Path]) -> list[float]:
    out = subprocess.run(
        [sys.executable, str(REPLAY), *map(str, paths)], capture_output=True, text=True, check=True
    )
    return [float(line) for line in out.stdout.split()]


def test_plain_mujoco_replays_the_fitness_bit_for_bit(tmp_path: Path) -> None:
    # the original's evolved elites (every encoding, gaits that go far) and random creatures
    rows = [json.loads(line) for line in ELITES.read_text().splitlines()]
    chosen = [Blueprint.from_dict(r["blueprint"]) for r in rows[::6]]
    rng = np.random.default_rng(4)
    for name in ENCODING_NAMES:
        encoding = get_encoding(name)
        for _ in range(3):
            genome = encoding.random_genome(rng)
            for _ in range(3):
                genome = encoding.mutate(genome, MutationRates(0.3, 0.3, 0.2), rng)
            chosen.append(encoding.develop(genome))
    paths = []
    for i, bp in enumerate(chosen):
        paths.append(tmp_path / f"c{i}.xml")
        write_creature(paths[-1], bp)
    evaluator = Evaluator()
    assert _replayed(paths) == [evaluator(bp).fitness for bp in chosen]
    assert {r["encoding"] for r in rows[::6]} == set(ENCODING_NAMES)


def test_binary_model_and_the_cli(tmp_path: Path, capsys) -> None:
    row = json.loads(ELITES.read_text().splitlines()[0])
    bp = Blueprint.from_dict(row["blueprint"])
    write_creature(tmp_path / "c.mjb", bp)
    a, b = _arrays(
        mujoco.MjModel.from_binary_path(str(tmp_path / "c.mjb"))
    ), _arrays(creature_spec(bp).compile())
    assert all(np.array_equal(a[k], b[k]) for k in a)
    (tmp_path / "bp.json").write_text(bp.to_json())
    assert main(["evaluate", str(tmp_path / "bp.json"), "--mjcf", str(tmp_path / "out.xml")]) == 0
    reported = json.loads(capsys.readouterr().out)["fitness"]
    assert _replayed([tmp_path / "out.xml"]) == [reported]
