"""Run configuration: TOML round trip, defaults, and one-line errors naming the key."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from rem2d_mj.config import RunConfig, load_config
from rem2d_mj.errors import ConfigError


def test_toml_round_trip(tmp_path: Path) -> None:
    cfg = RunConfig(encoding="ce", seed=9).replace(
        ea={"population": 30, "evaluations": 600, "elitism": 2, "controller_rate": 0.1},
        terrain={"seed": 5, "mode": "modern", "roughness": 0.5},
        simulation={"timestep": 0.005},
        evaluation={"backend": "dask", "scheduler": "tcp://127.0.0.1:8786"},
        store={"save_every": 5},
    )
    (tmp_path / "c.toml").write_text(cfg.to_toml())
    assert load_config(tmp_path / "c.toml") == cfg
    assert cfg.ea.n_generations == 20


def test_toml_of_strings_with_newlines_quotes_and_backslashes_reads_back(tmp_path: Path) -> None:
    # the hand-written TOML writer put a newline inside a basic string: invalid TOML
    cfg = RunConfig().replace(evaluation={"backend": "dask", "scheduler": 'tcp://a:1\n"b"\\c\tdé'})
    text = cfg.to_toml()
    assert tomllib.loads(text)["evaluation"]["scheduler"] == 'tcp://a:1\n"b"\\c\tdé'
    (tmp_path / "c.toml").write_text(text, encoding="utf-8")
    assert load_config(tmp_path / "c.toml") == cfg


def test_defaults_are_the_papers() -> None:
    cfg = RunConfig()
    assert (
        cfg.ea.population, cfg.ea.tournament_size, cfg.ea.sigma, cfg.ea.n_generations
    ) == (100, 4, 0.2, 1000)
    assert (cfg.limits.max_depth, cfg.limits.max_modules) == (8, 20)
    assert (cfg.terrain.seed, cfg.terrain.mode) == (4, "legacy")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('encoding = "lsys"', "unknown encoding 'lsys'; did you mean 'lsystem'?"),
        ("[ea]\npopulaton = 5", r"\[ea\]: unknown key 'populaton'; did you mean 'population'\?"),
        ("[ea]\ntournament_size = 'four'", r"\[ea\] tournament_size: expected an int >= 1, got 'four'"),
        ("[ea]\ncontroller_rate = 1.5", r"\[ea\] controller_rate: expected a number in \[0, 1\]"),
        ("[ea]\ngenerations = 3\nevaluations = 300", "generations or evaluations, not both"),
        ("[ea]\nelitism = 100", "elitism: 100 must be below the population"),
        ("[evaluation]\nbackend = 'proces'", "did you mean 'process'"),
        ("[simulation]\ntimestep = 0.003", "must divide the control step"),
        ("[limits]\nmax_depth = 0", "max_depth: expected an int >= 1"),
        ("[terrain]\nmode = 'old'", "mode: expected one of legacy, modern"),
        ("[colour]\nx = 1", "unknown key 'colour'"),
        ("[ea\n", "not valid TOML"),
    ],
)
def test_bad_files_give_one_line_errors(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_config(path)
    assert "\n" not in str(info.value)


def test_missing_file() -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_config("/nonexistent/run.toml")
