"""Blueprints: limits, pre-order, the versioned JSON round trip and errors that name the field."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import given, settings

from rem2d_mj.blueprint import Blueprint, Limits, Node, load_blueprint, save_blueprint
from rem2d_mj.errors import BlueprintError
from rem2d_mj.modules import Disc, Rectangle, Site
from tests.strategies import blueprints


def chain(n: int) -> Blueprint:
    nodes = [Node(Rectangle())] + [Node(Disc(), parent=i, site=Site.TOP) for i in range(n - 1)]
    return Blueprint(tuple(nodes), Limits(max_depth=32, max_modules=64))


@settings(max_examples=100, deadline=None)
@given(blueprints())
def test_json_round_trip_is_identity(bp: Blueprint) -> None:
    again = Blueprint.from_json(bp.to_json())
    assert again == bp
    assert again.to_dict() == bp.to_dict()
    assert json.loads(again.to_json()) == json.loads(bp.to_json())


def test_file_round_trip(tmp_path: Path) -> None:
    bp = chain(5)
    save_blueprint(bp, tmp_path / "b.json")
    assert load_blueprint(tmp_path / "b.json") == bp
    assert json.loads((tmp_path / "b.json").read_text())["format"] == "rem2d-mj/blueprint"


def test_depth_counts_levels_and_limits_are_errors() -> None:
    assert chain(1).depth == 1 and chain(8).depth == 8
    nodes = chain(9).nodes
    with pytest.raises(BlueprintError, match="depth 9 exceeds the limit of 8"):
        Blueprint(nodes)
    many = [Node(Rectangle())] + [Node(Disc(), parent=0, site=s) for s in Site]
    Blueprint(tuple(many), Limits(max_modules=4))
    with pytest.raises(BlueprintError, match="4 modules exceed the limit of 3"):
        Blueprint(tuple(many), Limits(max_modules=3))


def test_structure_errors() -> None:
    with pytest.raises(BlueprintError, match="at least the root"):
        Blueprint(())
    with pytest.raises(BlueprintError, match=r"nodes\[2\].site: site 'top' of node 0 is already taken"):
        Blueprint(
            (Node(Rectangle()), Node(Disc(), parent=0, site=Site.TOP), Node(Disc(), parent=0, site=Site.TOP))
        )
    with pytest.raises(BlueprintError, match=r"nodes\[1\].parent"):
        Blueprint((Node(Rectangle()), Node(Disc(), parent=1, site=Site.TOP)))
    with pytest.raises(BlueprintError, match="pre-order"):
        Blueprint(
            (
                Node(Rectangle()),
                Node(Disc(), parent=0, site=Site.LEFT),
                Node(Disc(), parent=0, site=Site.RIGHT),
                Node(Disc(), parent=1, site=Site.TOP),
            )
        )


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.update(format="other"), "blueprint.format"),
        (lambda d: d.update(version=7), "blueprint.version: unsupported version 7"),
        (
            lambda d: d["nodes"][1]["module"].update(width=1.4),
            r"blueprint.nodes\[1\].module.width: 1.4 is outside \[0.5, 1\]"
        ),
        (
            lambda d: d["nodes"][1]["module"].update(type="triangle"),
            r"nodes\[1\].module.type: expected 'rectangle' or 'disc'"
        ),
        (lambda d: d["nodes"][1].update(site="lefft"), "did you mean 'left'"),
        (
            lambda d: d["nodes"][1]["controller"].update(amplitude="big"),
            r"controller.amplitude: expected a finite number"
        ),
        (
            lambda d: d["nodes"][1]["controller"].update(frequency=9.0),
            r"controller.frequency: 9.0 is outside"
        ),
        (lambda d: d["nodes"][1].update(colour=3), r"nodes\[1\]: unknown key 'colour'"),
        (lambda d: d["nodes"][1]["module"].pop("height"), r"module.height: missing"),
        (lambda d: d.update(nodes="x"), "blueprint.nodes: expected a list"),
        (lambda d: d["nodes"][0].update(template=9), r"nodes\[0\].template"),
    ],
)
def test_bad_files_name_the_field(tmp_path: Path, mutate, message: str) -> None:
    bp = Blueprint((Node(Rectangle(), template=0), Node(Rectangle(), parent=0, site=Site.LEFT, template=1)))
    data = bp.to_dict()
    mutate(data)
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(BlueprintError, match=message):
        load_blueprint(tmp_path / "bad.json")


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.update(metadata={"note": "x"}), r"^blueprint: unknown key 'metadata'"),
        (lambda d: d["nodes"][1].update(id=7), r"^blueprint\.nodes\[1\]: unknown key 'id'"),
    ],
)
def test_undocumented_keys_are_refused(mutate, message: str) -> None:
    """The reader once accepted and ignored ``metadata`` and a node's ``id``; they are unknown keys now."""
    data = Blueprint((Node(Rectangle()), Node(Disc(), parent=0, site=Site.TOP))).to_dict()
    mutate(data)
    with pytest.raises(BlueprintError, match=message):
        Blueprint.from_dict(data)


def test_errors_carry_their_location() -> None:
    data = Blueprint((Node(Rectangle()), Node(Disc(), parent=0, site=Site.TOP))).to_dict()
    data["nodes"][1]["module"]["radius"] = 2.0
    with pytest.raises(BlueprintError) as info:
        Blueprint.from_dict(data)
    assert info.value.at == ("blueprint", "nodes", 1, "module", "radius")
    assert info.value.problem == "2.0 is outside [0.25, 0.5]"
    assert str(info.value) == "blueprint.nodes[1].module.radius: 2.0 is outside [0.25, 0.5]"


def test_not_json_and_missing_file(tmp_path: Path) -> None:
    (tmp_path / "x.json").write_text("{nope")
    with pytest.raises(BlueprintError, match="not valid JSON"):
        load_blueprint(tmp_path / "x.json")
    with pytest.raises(BlueprintError, match="cannot read"):
        load_blueprint(tmp_path / "missing.json")


def test_helpers() -> None:
    bp = Blueprint(
        (
            Node(Rectangle()),
            Node(Disc(), parent=0, site=Site.LEFT),
            Node(Disc(), parent=1, site=Site.TOP),
            Node(Rectangle(angle=math.pi / 3), parent=0, site=Site.TOP),
        )
    )
    assert bp.children(0) == (1, 3)
    assert bp.subtree(1) == (1, 2)
    assert bp.free_sites(0) == (Site.RIGHT,)
    assert bp.leaves() == (2, 3)
    assert bp.node_depth(2) == 3
