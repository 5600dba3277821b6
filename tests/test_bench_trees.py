"""scripts/bench_trees.py: two trees' whole ÷ bare side by side (here the checkout against itself)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests._scripts import ROOT, load_script

bench_trees = load_script("bench_trees")


def test_a_tree_against_itself_gives_a_ratio_per_run(capsys: pytest.CaptureFixture[str]) -> None:
    argv = [str(ROOT), str(ROOT), "--rounds", "1", "--passes", "1", "--per-encoding", "1"]
    assert bench_trees.main(argv) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.strip().splitlines()]
    assert [line["tree"] for line in lines[:2]] == [str(ROOT)] * 2
    assert all(line["ratio"] > 0 for line in lines[:2])
    assert list(lines[2]["median_ratio"]) == [str(ROOT)]


def test_a_folder_that_is_not_a_checkout_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        bench_trees.main([str(tmp_path)])
    assert info.value.code == 2
    assert "is not a checkout of rem2d-mj" in capsys.readouterr().err
