"""Mesh export: a creature's expressed modules in the build pose as GLB and STL."""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh

from rem2d_mj.blueprint import Blueprint, Node, save_blueprint
from rem2d_mj.cli import main
from rem2d_mj.encodings import get_encoding
from rem2d_mj.errors import RenderError
from rem2d_mj.evaluation import prepare
from rem2d_mj.export import DISC_SECTIONS, creature_scene, export_mesh
from rem2d_mj.mjcf import MODULE_THICKNESS
from rem2d_mj.modules import Disc, Rectangle, Site
from rem2d_mj.morphology import Morphology, place

# modules stacked on top sites of rectangles touch along edges but never overlap
STACK = Blueprint(
    (
        Node(Rectangle(0.8, 0.6), template=0),
        Node(Rectangle(0.5, 0.9), parent=0, site=Site.TOP, template=2),
        Node(Rectangle(1.0, 0.5), parent=1, site=Site.TOP, template=3),
        Node(Disc(0.4), parent=2, site=Site.TOP, template=5),
    )
)
DISC_VOLUME_FACTOR = DISC_SECTIONS / (2 * math.pi) * math.sin(2 * math.pi / DISC_SECTIONS)  # polygon / circle
# m: how far a 0.5 m disc's polygon may fall short
POLYGON_GAP = 0.5 * (1 - math.cos(math.pi / DISC_SECTIONS))


def _random_blueprints(n: int, seed: int = 8) -> list[Blueprint]:
    rng = np.random.default_rng(seed)
    encoding = get_encoding("lsystem")
    return [encoding.develop(encoding.random_genome(rng)) for _ in range(n)]


def _extents(morphology: Morphology) -> np.ndarray:
    """The (2, 3) bounds of the placed modules, from their parameters and poses alone."""
    points = []
    for m in morphology.modules:
        module = m.node.module
        if isinstance(module, Rectangle):
            c, s = math.cos(m.angle), math.sin(m.angle)
            for dx in (-module.width / 2, module.width / 2):
                for dz in (-module.height / 2, module.height / 2):
                    points.append((m.x + c * dx - s * dz, m.z + s * dx + c * dz))
        else:
            points += [(m.x - module.radius, m.z - module.radius), (m.x + module.radius, m.z + module.radius)]
    xz = np.array(points)
    low, high = xz.min(axis=0), xz.max(axis=0)
    return np.array([[low[0], -MODULE_THICKNESS, low[1]], [high[0], MODULE_THICKNESS, high[1]]])


def _module_volume(morphology: Morphology) -> float:
    total = 0.0
    for m in morphology.modules:
        area = m.node.module.area * (1.0 if isinstance(m.node.module, Rectangle) else DISC_VOLUME_FACTOR)
        total += area * 2 * MODULE_THICKNESS
    return total


def _covered_area(morphology: Morphology, n: int = 400_000, seed: int = 0) -> float:
    """Monte Carlo estimate of the area (m^2, x-z plane) the modules cover together."""
    (x0, _, z0), (x1, _, z1) = _extents(morphology)
    rng = np.random.default_rng(seed)
    x, z = rng.uniform(x0, x1, n), rng.uniform(z0, z1, n)
    inside = np.zeros(n, dtype=bool)
    for m in morphology.modules:
        module = m.node.module
        dx, dz = x - m.x, z - m.z
        if isinstance(module, Rectangle):
            c, s = math.cos(m.angle), math.sin(m.angle)
            u, v = c * dx + s * dz, -s * dx + c * dz  # into the module's frame
            inside |= (np.abs(u) <= module.width / 2) & (np.abs(v) <= module.height / 2)
        else:
            inside |= dx**2 + dz**2 <= module.radius**2
    return float(inside.mean() * (x1 - x0) * (z1 - z0))


@pytest.mark.parametrize("suffix", [".glb", ".stl"])
def test_mesh_bounds_match_the_morphology(tmp_path: Path, suffix: str) -> None:
    for i, blueprint in enumerate(_random_blueprints(6)):
        path = tmp_path / f"c{i}{suffix}"
        export_mesh(blueprint, path)
        loaded = trimesh.load(path)
        expected = _extents(place(blueprint))
        if suffix == ".glb":  # y up, as glTF specifies: (x, y, z) -> (x, z, -y)
            (x0, y0, z0), (x1, y1, z1) = expected
            expected = np.array([[x0, z0, -y1], [x1, z1, -y0]])
        np.testing.assert_allclose(loaded.bounds, expected, atol=POLYGON_GAP + 1e-5)


def test_stl_is_the_watertight_union_of_overlapping_modules(tmp_path: Path) -> None:
    blueprint = max(_random_blueprints(12, seed=3), key=lambda b: len(place(b).modules))
    morphology = place(blueprint)
    export_mesh(blueprint, tmp_path / "u.stl")
    export_mesh(blueprint, tmp_path / "parts.stl", union=False)
    union, parts = trimesh.load(tmp_path / "u.stl"), trimesh.load(tmp_path / "parts.stl")
    assert union.is_watertight and union.is_volume
    assert parts.volume == pytest.approx(_module_volume(morphology), rel=1e-5)
    covered = 2 * MODULE_THICKNESS * _covered_area(morphology)
    assert union.volume == pytest.approx(covered, rel=0.02)
    assert parts.volume > 1.1 * covered  # side by side, the solids count their overlaps twice


def test_glb_has_one_named_coloured_body_per_expressed_module(tmp_path: Path) -> None:
    blueprint = next(
        b for b in _random_blueprints(200, seed=2) if place(b).culled and len(place(b).modules) > 3
    )
    morphology = place(blueprint)
    export_mesh(blueprint, tmp_path / "c.glb")
    scene = trimesh.load(tmp_path / "c.glb")
    assert isinstance(scene, trimesh.Scene)
    assert sorted(scene.geometry) == sorted(f"m{i}_geom" for i in morphology.expressed)
    assert len(scene.geometry) == len(morphology.modules) < len(blueprint)
    template0 = next(m for m in morphology.modules if m.node.template == 0)
    colours = scene.geometry[f"m{template0.index}_geom"].visual.face_colors
    assert (colours == [68, 1, 84, 255]).all()  # template0 = viridis(0) in mjcf_templates/scene.xml


def test_modules_sit_where_the_mjcf_builds_them() -> None:
    blueprint = _random_blueprints(30)[-1]
    prepared = prepare(blueprint)
    data = mujoco.MjData(prepared.model)
    mujoco.mj_forward(prepared.model, data)
    scene = creature_scene(blueprint)
    assert len(scene.graph.nodes_geometry) == len(prepared.morphology.modules)
    for node in scene.graph.nodes_geometry:
        transform, _ = scene.graph[node]
        body = prepared.model.body(node).id
        np.testing.assert_allclose(transform[:3, 3], data.xpos[body], atol=1e-9)
        np.testing.assert_allclose(transform[:3, :3], data.xmat[body].reshape(3, 3), atol=1e-9)


def test_stl_loads_back_with_the_modules_volume(tmp_path: Path) -> None:
    export_mesh(STACK, tmp_path / "stack.stl")
    mesh = trimesh.load(tmp_path / "stack.stl")
    assert isinstance(mesh, trimesh.Trimesh) and mesh.is_watertight
    assert mesh.volume == pytest.approx(_module_volume(place(STACK)), rel=1e-6)
    np.testing.assert_allclose(mesh.bounds, _extents(place(STACK)), atol=1e-6)
    scene = creature_scene(STACK)
    assert all(g.is_volume for g in scene.geometry.values())
    assert sum(g.volume for g in scene.geometry.values()) == pytest.approx(mesh.volume, rel=1e-6)


def test_bad_suffix_is_a_one_line_error_and_writes_nothing(tmp_path: Path) -> None:
    with pytest.raises(RenderError, match=r"unknown mesh format '.obj'; use .glb or .stl$"):
        export_mesh(STACK, tmp_path / "c.obj")
    assert list(tmp_path.iterdir()) == []


def test_cli_evaluate_writes_the_mesh(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    save_blueprint(STACK, tmp_path / "stack.json")
    assert main(["evaluate", str(tmp_path / "stack.json"), "--mesh", str(tmp_path / "stack.glb")]) == 0
    assert json.loads(capsys.readouterr().out)["modules"] == 4
    assert len(trimesh.load(tmp_path / "stack.glb").geometry) == 4
    assert main(["evaluate", str(tmp_path / "stack.json"), "--mesh", str(tmp_path / "stack.ply")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "use .glb or .stl" in err
