"""MAP-Elites: short runs per descriptor choice, the archive's rules and file, determinism, resume, errors."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from rem2d_mj.blueprint import Blueprint, Limits
from rem2d_mj.cli import main
from rem2d_mj.config import MORPHOLOGY_BOUNDS, QDConfig, RunConfig, load_config
from rem2d_mj.encodings import get_encoding
from rem2d_mj.errors import ConfigError
from rem2d_mj.evaluation import EvaluationResult
from rem2d_mj.evolution import evolve, resume
from rem2d_mj.evolution.map_elites import (
    Archive,
    describe,
    descriptor_space,
)
from rem2d_mj.evolution.toolbox import Individual
from rem2d_mj.store import (
    ARCHIVE_FORMAT,
    QD_LOG_FIELDS,
    read_csv,
    read_elites,
    read_population,
    saved_generations,
)

needs_ribs = pytest.mark.skipif(importlib.util.find_spec("ribs") is None,
                                reason="pyribs not installed: pip install 'rem2d-mj[qd]'")
MAX_STEPS = 300  # control steps per evaluation: short runs, same code path


def small(encoding: str = "direct", descriptors: str = "morphology", **ea: object) -> RunConfig:
    return RunConfig(encoding=encoding, seed=3).replace(
        ea={"population": 8, "generations": 4, **ea},
        evaluation={"backend": "serial"},
        simulation={"max_steps": MAX_STEPS},
        qd={"algorithm": "map-elites", "descriptors": descriptors},
    )


def outputs(run: Path) -> dict:
    """Everything a MAP-Elites run's results consist of (timing excluded: it is not deterministic)."""
    return {
        name: (run / name).read_text()
        for name in ("archive.json", "qd_log.csv", "log.csv", "checkpoint.json", "best.json")
    } | {"elites": read_elites(run), "populations": [read_population(run, g) for g in saved_generations(run)]}


@pytest.fixture(scope="module")
def morphology_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if importlib.util.find_spec("ribs") is None:
        pytest.skip("pyribs not installed: pip install 'rem2d-mj[qd]'")
    run = tmp_path_factory.mktemp("qd") / "morphology"
    evolve(small("lsystem"), run)
    return run


def _check_run(run: Path, config: RunConfig) -> None:
    rows = read_csv(run / "qd_log.csv")
    assert list(rows[0]) == list(QD_LOG_FIELDS)
    assert [r["generation"] for r in rows] == [0, 1, 2, 3]
    assert [r["evaluations"] for r in rows] == [8, 16, 24, 32]
    for column in ("filled", "coverage", "qd_score", "best_fitness"):
        values = [r[column] for r in rows]
        assert values == sorted(values), column  # an archive never loses a cell or an elite's fitness
    archive = json.loads((run / "archive.json").read_text())
    assert archive["format"] == ARCHIVE_FORMAT and archive["generation"] == 3
    assert len(archive["cells"]) == archive["filled"] == rows[-1]["filled"] > 0
    assert archive["coverage"] == archive["filled"] / archive["n_cells"]
    assert math.isclose(archive["qd_score"], sum(c["fitness"] for c in archive["cells"]))
    space = descriptor_space(config.qd, config.limits)
    encoding = get_encoding(config.encoding, config.limits)
    ny = space.resolution[1]
    indices = [c["index"] for c in archive["cells"]]
    assert indices == sorted(set(indices))
    for cell in archive["cells"]:
        i, j = cell["cell"]
        assert cell["index"] == i * ny + j
        blueprint = Blueprint.from_dict(cell["blueprint"])
        assert encoding.develop(encoding.from_json(cell["genome"])) == blueprint
        assert tuple(cell["descriptor"]) == describe(space.descriptors, blueprint)
        for axis, (value, (low, high), n, k) in enumerate(
            zip(cell["descriptor"], space.bounds, space.resolution, cell["cell"], strict=True)
        ):
            assert low + k * (high - low) / n <= value <= low + (k + 1) * (high - low) / n, axis
    assert archive["best_fitness"] == max(c["fitness"] for c in archive["cells"]) == rows[-1]["best_fitness"]
    # the EA's files too: the generation's evaluated offspring are its population
    assert [r["generation"] for r in read_csv(run / "log.csv")] == [0, 1, 2, 3]
    assert len(read_population(run, 3)) == 8
    assert json.loads((run / "best.json").read_text())["fitness"] == archive["best_fitness"]


@needs_ribs
def test_morphology_run_fills_a_consistent_archive(morphology_run: Path) -> None:
    _check_run(morphology_run, small("lsystem"))


@needs_ribs
def test_size_run_uses_an_integer_grid(tmp_path: Path) -> None:
    config = small("direct", "size")
    evolve(config, tmp_path / "run")
    _check_run(tmp_path / "run", config)
    archive = json.loads((tmp_path / "run" / "archive.json").read_text())
    assert archive["resolution"] == [20, 20] and archive["names"] == ["modules", "leaves"]
    for cell in archive["cells"]:
        modules, leaves = cell["descriptor"]
        assert cell["cell"] == [modules - 1, leaves - 1]


@needs_ribs
def test_same_seed_same_archive_and_resume_equals_uninterrupted(tmp_path: Path) -> None:
    config = small("cppn", generations=6)
    evolve(config, tmp_path / "full")
    evolve(config, tmp_path / "again")
    assert outputs(tmp_path / "full") == outputs(tmp_path / "again")
    evolve(config.replace(ea={"generations": 3}), tmp_path / "part")
    # as if killed after generation 3's archive files but before its checkpoint
    with open(tmp_path / "part" / "qd_log.csv", "a", encoding="utf-8") as fh:
        fh.write("3,32,1,0.1,1.0,1.0,1.0,0,0\n")
    (tmp_path / "part" / "archive.json").write_text("{}")
    resume(tmp_path / "part", generations=6)
    assert outputs(tmp_path / "full") == outputs(tmp_path / "part")
    evolve(config.replace(seed=4), tmp_path / "other")
    assert outputs(tmp_path / "other")["archive.json"] != outputs(tmp_path / "full")["archive.json"]


def _individual(blueprint: Blueprint, fitness: float, *, flags: tuple[str, ...] = ()) -> Individual:
    ind = Individual(None, blueprint)
    ind.result = EvaluationResult(fitness=fitness, steps=1, final_x=fitness, caught=False, flags=flags,
                                  expressed=tuple(range(len(blueprint))), culled=())
    ind.fitness.values = (fitness,)
    return ind


@needs_ribs
def test_archive_keeps_the_strictly_fittest_and_lists_elites_in_cell_order() -> None:
    encoding = get_encoding("direct")
    rng = np.random.default_rng(0)
    sizes: dict[int, Blueprint] = {}
    while len(sizes) < 3:
        blueprint = encoding.develop(encoding.random_genome(rng))
        sizes.setdefault(len(blueprint), blueprint)
    big, mid, small_ = (sizes[k] for k in sorted(sizes, reverse=True))
    archive = Archive(descriptor_space(QDConfig(descriptors="size"), Limits()), seed=0)
    first, tie, fitter = _individual(big, 5.0), _individual(big, 5.0), _individual(big, 6.0)
    # failures never enter
    assert archive.add([first, _individual(mid, 4.0, flags=("exploded",))], [0, 0]) == (1, 0)
    assert archive.add([tie, _individual(small_, 3.0)], [1, 1]) == (1, 0)  # a tie keeps the old elite
    assert [e.individual for e in archive.elites() if e.fitness == 5.0] == [first]
    assert archive.add([fitter, _individual(big, 6.0)], [2, 2]) == (0, 1)  # first of the fittest wins
    elites = archive.elites()
    assert [e.index for e in elites] == sorted(e.index for e in elites)
    assert [(e.individual, e.generation) for e in elites if e.fitness == 6.0] == [(fitter, 2)]
    assert len(archive) == 2


def _layout_extreme(score: object, limits: Limits) -> float:
    """The largest sum of ``score(x, y)`` over the layout's nodes of any tree within ``limits``.

    Exhaustive: a knapsack over the full ternary tree of sites, each subtree's best sum per size.
    """

    def best(x: float, y: float, heading: float, depth: int) -> list[float]:
        table = [-math.inf] * (limits.max_modules + 1)
        table[1] = score(x, y)  # type: ignore[operator]
        if depth + 1 < limits.max_depth:
            for sign in (-1, 0, 1):
                h = heading + sign * 2 * math.pi / 2 ** (depth + 1.5)
                child = best(x + math.sin(h), y + math.cos(h), h, depth + 1)
                merged = table[:]
                for k, a in enumerate(table):
                    for j, b in enumerate(child[: limits.max_modules + 1 - k]):
                        if a > -math.inf and b > -math.inf:
                            merged[k + j] = max(merged[k + j], a + b)
                table = merged
        return table

    return max(best(0.0, 0.0, 0.0, 0))


def test_default_morphology_bounds_hold_every_tree_within_the_papers_limits() -> None:
    limits = Limits()
    x_max = _layout_extreme(lambda x, y: x, limits)
    y_max = _layout_extreme(lambda x, y: y, limits)
    y_min = -_layout_extreme(lambda x, y: -y, limits)
    assert (round(x_max, 1), round(y_min, 1), round(y_max, 1)) == (101.0, -98.8, 106.9)  # docs/map-elites.md
    (x_low, x_high), (y_low, y_high) = MORPHOLOGY_BOUNDS
    assert x_low < -x_max and x_max < x_high and y_low < y_min and y_max < y_high


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[qd]\nalgorithm = 'map-elite'",
            r"\[qd\] algorithm: unknown algorithm 'map-elite'; did you mean 'map-elites'\?"
        ),
        ("[qd]\ndescriptors = 'sizes'", "did you mean 'size'"),
        ("[qd]\ndescriptor = 'size'", r"\[qd\]: unknown key 'descriptor'; did you mean 'descriptors'\?"),
        ("[qd]\nresolution = [0, 5]", r"\[qd\] resolution\[0\]: expected an int >= 1, got 0"),
        ("[qd]\nresolution = 20", r"\[qd\] resolution: expected a list of 2 ints"),
        ("[qd]\nbounds = [[1, 0], [0, 1]]", r"\[qd\] bounds\[0\]: expected \[\[low, high\], \[low, high\]\]"),
        (
            "[qd]\nalgorithm = 'map-elites'\n[ea]\nelitism = 2",
            r"\[ea\] elitism: not used by \[qd\] algorithm = 'map-elites'"
        ),
    ],
)
def test_bad_qd_config_gives_one_line_errors(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_config(path)
    assert "\n" not in str(info.value)


def test_qd_config_toml_round_trip(tmp_path: Path) -> None:
    config = small("ce", "size").replace(qd={"resolution": [10, 8], "bounds": [[0.5, 20.5], [0, 16]]})
    (tmp_path / "c.toml").write_text(config.to_toml())
    assert load_config(tmp_path / "c.toml") == config
    assert config.qd.bounds == ((0.5, 20.5), (0.0, 16.0))


def test_missing_pyribs_is_a_one_line_error_naming_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "ribs", None)  # makes `import ribs` fail
    monkeypatch.setitem(sys.modules, "ribs.archives", None)
    with pytest.raises(ConfigError, match=r"pip install 'rem2d-mj\[qd\]'") as info:
        evolve(small(), tmp_path / "run")
    assert "\n" not in str(info.value)
    assert not (tmp_path / "run").exists()


@needs_ribs
def test_cli_flags_choose_map_elites(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "short.toml"
    config.write_text(f"[simulation]\nmax_steps = {MAX_STEPS}\n")
    args = ["evolve", "--config", str(config), "--encoding", "direct", "--population", "6",
            "--generations", "2", "--backend", "serial", "--quiet"]
    assert main([*args, "--descriptors", "size", "--resolution", "10", "-o", str(tmp_path / "run")]) == 0
    qd = json.loads((tmp_path / "run" / "run.json").read_text())["config"]["qd"]
    # run.json records the resolved grid: the resolution given and the size descriptors' default bounds
    assert qd == {"algorithm": "map-elites", "descriptors": "size", "resolution": [10, 10],
                  "bounds": [[0.5, 20.5], [0.5, 20.5]]}
    assert len(read_csv(tmp_path / "run" / "qd_log.csv")) == 2
    assert main(["resume", str(tmp_path / "run"), "--generations", "3", "--quiet"]) == 0
    assert len(read_csv(tmp_path / "run" / "qd_log.csv")) == 3
    capsys.readouterr()
    assert main([*args, "--algorithm", "map-elites", "--plus", "-o", str(tmp_path / "bad")]) == 2
    assert "plus_selection: not used by [qd] algorithm = 'map-elites'" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


@needs_ribs
def test_heat_map_and_progress_figures(morphology_run: Path, tmp_path: Path) -> None:
    from rem2d_mj.analysis.qd import plot_archive, plot_qd_progress

    paths = plot_archive(morphology_run, tmp_path / "figures")
    assert [p.suffix for p in paths] == [".png", ".svg"]
    assert all(p.stat().st_size > 0 for p in paths)
    assert paths[0].read_bytes().startswith(b"\x89PNG")
    progress = plot_qd_progress([morphology_run, tmp_path / "not_a_run"], tmp_path / "figures")
    assert progress[0].read_bytes().startswith(b"\x89PNG")
