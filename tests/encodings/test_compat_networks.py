"""The generator networks' compatibility switches restore the original's growth, network and mutation.

Each switch is checked against what the reference (shared/reference/gym_rem2d_original.md, §5.3
and §5.4) says the original does, and against the default, which must stay as it was.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rem2d_mj.blueprint import DEFAULT_LIMITS, Limits
from rem2d_mj.encodings import PROFILES, Compat, MutationRates, get_encoding
from rem2d_mj.encodings._activations import ACTIVATIONS
from rem2d_mj.encodings._network import develop_tree, n_outputs, query_grid, set_morph
from rem2d_mj.encodings.cellular import (
    CellularGenome,
    Division,
    Product,
    Scheme,
    _CellNetwork,
    _mutate_scheme,
    _mutate_scheme_original,
    _OriginalCellNetwork,
)
from rem2d_mj.encodings.cellular import network_outputs as ce_outputs
from rem2d_mj.encodings.cppn import CppnConnection, CppnGenome, CppnNode
from rem2d_mj.encodings.cppn import network_outputs as cppn_outputs
from rem2d_mj.encodings.templates import Template, random_templates
from rem2d_mj.modules import (
    DISC_ANGLE_RANGE,
    DISC_RADIUS_RANGE,
    RECT_ANGLE_RANGE,
    RECT_SIZE_RANGE,
    Disc,
    Rectangle,
)

NEW_SWITCHES = ("network_outputs", "network_growth", "cppn_evaluation", "ce_network", "ce_mutation")
OUTPUTS = Compat(network_outputs=True)
GROWTH = Compat(network_growth=True)
TEMPLATES = random_templates(np.random.default_rng(0))
ORIGINAL = PROFILES["original"]


def _constant(*outputs: float) -> Any:
    row = np.array(outputs, dtype=np.float64)

    def network(inputs: np.ndarray) -> np.ndarray:
        return np.tile(row, (len(inputs), 1))

    return network


def test_the_original_profile_has_every_new_switch_and_the_default_none() -> None:
    for name in NEW_SWITCHES:
        assert getattr(ORIGINAL, name) and not getattr(Compat(), name)
    assert n_outputs(Compat()) == 6 and n_outputs(OUTPUTS) == 9


# --- network_outputs (G2-G6) ----------------------------------------------------------------------


def test_original_outputs_make_setmorph_squares_and_read_the_controller_in_its_order() -> None:
    # o0 express, o1 template (0.0 -> int(3.5) = 3), o2-o4 setMorph, o5 amplitude, o6 phase,
    # o7 offset, o8 frequency
    network = _constant(1.0, 0.0, 0.4, -0.7, 0.0, 0.2, -0.3, 0.1, 0.6)
    blueprint = develop_tree(network, TEMPLATES, Limits(2, 20), compat=OUTPUTS)
    assert len(blueprint) == 4
    for node in blueprint.nodes[1:]:
        assert node.template == 3
        assert (node.module.width, node.module.height) == (0.5, 0.5)  # 0.25 * 0.4 + 0.25 clamped
        assert node.module.angle == pytest.approx(math.pi / 2)  # (o4 + 1) / 2 * pi
        c = node.controller
        assert (c.amplitude, c.phase) == pytest.approx((0.6, -0.3))
        assert c.frequency == pytest.approx(5 * 0.6)
        assert c.offset == pytest.approx(min(0.1 * math.pi, TEMPLATES[3].module.angle / 2))
    # the default reads the same row as express, template, amplitude, phase, frequency, offset
    default = develop_tree(network, TEMPLATES, Limits(2, 20))
    assert default.nodes[1].template == 4 and default.nodes[1].module == TEMPLATES[4].module


@pytest.mark.parametrize(
    ("o1", "original", "fixed"), [(-1.0, 0, 0), (0.99, 6, 7), (0.999999, 6, 7), (1.0, 7, 7), (5.0, 7, 7)]
)
def test_original_template_index_reaches_7_only_at_saturation(o1: float, original: int, fixed: int) -> None:
    for compat, expected in ((OUTPUTS, original), (Compat(), fixed)):
        outputs = [1.0, o1] + [0.0] * 7
        blueprint = develop_tree(_constant(*outputs), TEMPLATES, Limits(2, 20), compat=compat)
        assert blueprint.nodes[1].template == expected


def test_original_offset_is_clamped_by_the_templates_angle_not_the_childs() -> None:
    templates = list(TEMPLATES)
    templates[0] = Template(Rectangle(0.7, 0.7, math.pi), templates[0].controller)  # bound pi/2
    # o4 = -1: setMorph gives the child angle 0, whose own bound would be 0
    network = _constant(1.0, -1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0)
    child = develop_tree(network, tuple(templates), Limits(2, 20), compat=OUTPUTS).nodes[1]
    assert child.template == 0 and child.module.angle == 0.0
    assert child.controller.offset == pytest.approx(math.pi / 2)


@settings(max_examples=200, deadline=None)
@given(
    v1=st.floats(allow_nan=False),
    v3=st.floats(allow_nan=False),
    disc=st.booleans(),
)
def test_set_morph_keeps_modules_in_range_and_boxes_square(v1: float, v3: float, disc: bool) -> None:
    module = TEMPLATES[5 if disc else 1].module
    morphed = set_morph(module, v1, v3)
    assert type(morphed) is type(module)
    if isinstance(morphed, Rectangle):
        assert morphed.width == morphed.height  # the original's height used v1 as well
        assert RECT_SIZE_RANGE[0] <= morphed.width <= RECT_SIZE_RANGE[1]
        if v1 <= 1.0:
            assert morphed.width == 0.5  # "CPPN/CE boxes are 0.5 x 0.5 squares in practice"
    else:
        assert isinstance(morphed, Disc)
        assert DISC_RADIUS_RANGE[0] <= morphed.radius <= DISC_RADIUS_RANGE[1]
        if v1 >= -1.0:
            assert morphed.radius == 0.5  # "every non-root disc r = 0.5"


@settings(max_examples=300, deadline=None)
@given(v1=st.floats(), v3=st.floats(), disc=st.booleans())
def test_set_morph_clips_as_numpy_does_infinities_and_nan_included(v1: float, v3: float, disc: bool) -> None:
    # set_morph clips with min/max (numpy's per-call cost is most of it): numpy's values, bit for bit
    module = TEMPLATES[5 if disc else 1].module
    morphed = set_morph(module, v1, v3)
    with np.errstate(invalid="ignore"):
        if isinstance(module, Rectangle):
            size = float(np.clip(0.25 * v1 + 0.25, *RECT_SIZE_RANGE))
            angle = float(np.clip((v3 + 1.0) / 2.0 * math.pi, *RECT_ANGLE_RANGE))
            got = (morphed.width, morphed.height, morphed.angle)  # type: ignore[union-attr]
            expected = (size, size, angle)
        else:
            low = DISC_ANGLE_RANGE[0]
            radius = float(np.clip(v1 + 1.5, *DISC_RADIUS_RANGE))
            angle = float(np.clip(low + (v3 + 1.0) / 2.0 * (2.0 * math.pi - low), *DISC_ANGLE_RANGE))
            got = (morphed.radius, morphed.angle)  # type: ignore[union-attr]
            expected = (radius, angle)
    assert np.array(got).tobytes() == np.array(expected).tobytes()


# --- network_growth (G1, G7, G10) ---------------------------------------------------------------------


def test_original_inputs_give_the_root_1_and_templates_their_original_scale() -> None:
    grid = query_grid(8, original_inputs=True)
    assert grid.shape == (7, 9, 3, 3)
    assert grid[0, :, 0, 1].tolist() == [0.75, 0.5, 0.25, 0.0, -0.25, -0.5, -0.75, -1.0, 1.0]
    assert grid[:, 0, 0, 0].tolist() == pytest.approx([1 - 2 * d / 7 for d in range(7)])
    seen: list[np.ndarray] = []

    def network(inputs: np.ndarray) -> np.ndarray:
        seen.append(inputs)
        out = np.zeros((len(inputs), 6))
        out[:, 0] = np.where(inputs[:, 1] == 1.0, 1.0, 0.0)  # only the root's row expresses
        return out

    blueprint = develop_tree(network, TEMPLATES, DEFAULT_LIMITS, compat=GROWTH)
    assert len(blueprint) == 4  # the root queried with template input 1.0; its children not
    assert len(develop_tree(network, TEMPLATES, DEFAULT_LIMITS)) == 1  # the default root reads -1


def test_original_growth_cuts_an_overgrown_tree_depth_first() -> None:
    network = _constant(1.0, -1.0, 0.0, 0.0, 0.0, 0.0)  # express everywhere, template 0
    original = develop_tree(network, TEMPLATES, DEFAULT_LIMITS, compat=GROWTH)
    fixed = develop_tree(network, TEMPLATES, DEFAULT_LIMITS)
    assert len(original) == len(fixed) == 20

    def per_level(blueprint: Any) -> list[int]:
        levels = [1]
        for node in blueprint.nodes[1:]:
            levels.append(levels[node.parent] + 1)
        return [levels.count(k) for k in range(1, 5)]

    assert per_level(fixed) == [1, 3, 9, 7]  # breadth first, cut in creation order
    # the original: 19 nodes, one more parent expanded (22 > 20), then the first 20 in pre-order:
    # the third level's last two nodes go, the fourth level's 9 stay
    assert per_level(original) == [1, 3, 7, 9]
    assert [n.parent for n in original.nodes[:8]] == [None, 0, 1, 2, 2, 2, 1, 6]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), encoding=st.sampled_from(["cppn", "ce"]))
def test_the_original_profile_stays_within_the_limits(seed: int, encoding: str) -> None:
    limits = Limits(8, 20)
    profile = get_encoding(encoding, limits=limits, compat=ORIGINAL)
    rng = np.random.default_rng(seed)
    genome = profile.random_genome(rng)
    for _ in range(4):
        blueprint = profile.develop(genome)
        assert len(blueprint) <= 20 and blueprint.depth <= 8
        assert not any(isinstance(blueprint.nodes[n.parent].module, Disc) for n in blueprint.nodes[1:])
        assert profile.from_json(profile.to_json(genome)) == genome
        genome = profile.mutate(genome, MutationRates(0.5, 0.5, 0.5), rng)


# --- CPPN: 10 outputs (P4) and neat 0.92's evaluation (P6) ---------------------------------------------


def test_original_cppn_has_10_outputs_and_80_of_160_connections() -> None:
    encoding = get_encoding("cppn", compat=OUTPUTS)
    genome = encoding.random_genome(np.random.default_rng(1))
    assert sorted(n.key for n in genome.nodes) == list(range(20))  # 10 outputs, 10 hidden
    assert len(genome.connections) == 80
    assert cppn_outputs(genome, np.zeros((2, 3)), compat=OUTPUTS).shape == (2, 10)
    assert encoding.describe(genome).startswith("cppn: 10 hidden nodes")


def test_neat_092_leaves_nodes_without_a_full_input_path_at_zero() -> None:
    nodes = tuple(CppnNode(key=k, bias=0.3, response=1.0, activation="sin") for k in (*range(6), 6, 7))
    connections = (
        CppnConnection((-1, 0), 0.5, True, 1),  # o0 <- input: computed in both
        CppnConnection((6, 1), 0.5, True, 2),  # o1 <- hidden 6, which has no inputs
        CppnConnection((-2, 7), 0.5, True, 3),
        CppnConnection((7, 2), 0.5, True, 4),  # o2 <- hidden 7 <- input
    )
    genome = CppnGenome(nodes, connections, TEMPLATES)
    x = np.array([[0.2, -0.4, 1.0]])
    fixed = cppn_outputs(genome, x)[0]
    old = cppn_outputs(genome, x, compat=Compat(cppn_evaluation=True))[0]
    assert old[0] == fixed[0] == pytest.approx(math.sin(5 * (0.3 + 0.5 * 0.2)))
    assert old[2] == fixed[2] != 0.0
    assert old[1] == 0.0 and fixed[1] != 0.0  # neat 2.0: hidden 6 is a bias neuron, act(bias)
    assert old[3] == old[4] == old[5] == 0.0  # no connection at all: 0.0 in 0.92
    assert fixed[3] == pytest.approx(math.sin(5 * 0.3))  # act(bias) in 2.0


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_neat_092_outputs_are_neat_2s_or_zero(seed: int) -> None:
    encoding = get_encoding("cppn")
    rng = np.random.default_rng(seed)
    genome = encoding.random_genome(rng)
    for _ in range(3):
        genome = encoding.mutate(genome, MutationRates(0.5, 0.5, 0.5), rng)
    grid = query_grid(8).reshape(-1, 3)
    fixed = cppn_outputs(genome, grid)
    old = cppn_outputs(genome, grid, compat=Compat(cppn_evaluation=True))
    for j in range(6):
        assert np.array_equal(old[:, j], fixed[:, j], equal_nan=True) or not old[:, j].any()


def _single_share(encoding: str, compat: Compat, n: int = 300) -> tuple[float, float]:
    profile = get_encoding(encoding, compat=compat)
    rng = np.random.default_rng(12)
    sizes = np.array([len(profile.develop(profile.random_genome(rng))) for _ in range(n)])
    return float(np.mean(sizes == 1)), float(sizes.mean())


@pytest.mark.parametrize(("encoding", "mean"), [("cppn", 3.83), ("ce", 3.40)])
def test_the_profiles_initial_creatures_are_as_small_as_the_originals(encoding: str, mean: float) -> None:
    # the original's generation-0 dumps (300 genomes): mean size 3.83 (CPPN) and 3.40 (CE), most of
    # them single modules; "15-17 of 20 random CPPN genomes" gave single-module robots (ref 5.3)
    single, size = _single_share(encoding, ORIGINAL)
    assert 0.5 < single < 0.85
    assert abs(size - mean) < 1.0
    old_profile = Compat(**{name: True for name in ORIGINAL.switches if name not in NEW_SWITCHES})
    if encoding == "cppn":  # without the new switches the CPPN grows twice as many first modules
        assert _single_share(encoding, old_profile)[0] < 0.45


# --- ce_network (CE1-CE8, CE13, CE14) ------------------------------------------------------------------


def _scheme(*products: tuple[int, float, str], division: Division = Division.SEQUENTIAL) -> Scheme:
    return Scheme(tuple(Product(s, w, a) for s, w, a in products), division)


def _genome(*schemes: Scheme) -> CellularGenome:
    stable = [_scheme((k, 0.5, "sin")) for k in range(10)]  # one product, its own symbol: no growth
    stable[: len(schemes)] = schemes
    return CellularGenome(tuple(stable), TEMPLATES)


def test_original_sequential_division_moves_every_other_link() -> None:
    genome = _genome(
        _scheme((1, 0.5, "sin"), (2, 0.5, "sin")),  # 0: X (symbol 1) -> Y (symbol 2)
        _scheme((4, 0.5, "sin")),  # 1: X becomes symbol 4
        _scheme((3, 0.5, "sin"), (3, 0.5, "sin"), division=Division.PARALLEL),  # 2: Y, Y' in parallel
        _scheme((3, 0.5, "sin")),
        _scheme((5, 0.5, "sin"), (5, 0.5, "sin")),  # 4: X -> X' sequentially, X having 2 links
    )
    network = _OriginalCellNetwork(genome)
    assert network.n_cells == 4
    # new cells are appended: sweep order X, Y, Y', X' (layers 1, 2, 2, 2); X kept its 2nd link
    # (to Y') and got the bridge to X', which took only the 1st (to Y)
    assert [targets for _, _, targets in network.cells] == [(2, 3), (-1,), (-1,), (1,)]
    fixed = _CellNetwork(genome)
    assert fixed.n_cells == 4 and sum(len(links) for links in fixed.links) == 3  # X', Y, Y' fed once each


def test_original_parallel_division_links_the_inputs_a_sequential_one_left_on_record() -> None:
    genome = _genome(
        _scheme((1, 0.5, "sin"), (2, 0.5, "sin")),  # 0: X (symbol 1) -> Y (symbol 2)
        _scheme((3, 0.5, "sin"), (3, 0.5, "sin")),  # 1: X -> X' -> Y; Y still records X
        _scheme((4, 0.5, "sin")),
        _scheme((3, 0.5, "sin")),
        _scheme((5, 0.5, "sin"), (5, 0.5, "sin"), division=Division.PARALLEL),  # 4: Y, Y'' in parallel
    )
    # sweep order X, Y, X', Y'': the twin into Y'' comes from X, the recorded input, not from X'
    network = _OriginalCellNetwork(genome)
    assert [targets for _, _, targets in network.cells] == [(2, 3), (-1,), (1,), (-1,)]


def test_original_cells_stop_past_50_and_keep_their_activation_on_a_type_change() -> None:
    doubling = _genome(*[_scheme((0, 0.5, "sin"), (0, 0.5, "sin"), division=Division.PARALLEL)])
    assert _OriginalCellNetwork(doubling).n_cells == 51
    assert _CellNetwork(doubling).n_cells == 50
    renamed = _genome(_scheme((1, 0.5, "abs")), _scheme((1, 0.5, "cube")))
    assert [name for name, _, _ in _OriginalCellNetwork(renamed).cells] == ["abs"]
    assert _CellNetwork(renamed).activations == ("cube",)


SCHEMES = st.builds(
    Scheme,
    st.lists(
        st.builds(Product, st.integers(0, 9), st.floats(-1.0, 1.0), st.sampled_from(ACTIVATIONS)),
        min_size=1,
        max_size=2,
    ).map(tuple),
    st.sampled_from(list(Division)),
)


@settings(max_examples=60, deadline=None)
@given(schemes=st.lists(SCHEMES, min_size=10, max_size=10))
def test_original_ce_collapses_the_inputs_into_one_number(schemes: list[Scheme]) -> None:
    genome = CellularGenome(tuple(schemes), TEMPLATES)
    network = _OriginalCellNetwork(genome, 9)
    assert network.n_cells <= 51
    grid = query_grid(8)
    out = network(grid.reshape(-1, 3)).reshape(grid.shape[:-1] + (9,))
    if len(network.input_links) < 3:  # the site (the third input) reaches no link
        assert np.array_equal(out[:, :, 0], out[:, :, 1], equal_nan=True)
        assert np.array_equal(out[:, :, 0], out[:, :, 2], equal_nan=True)
    if len(network.input_links) == 1:  # only the depth does
        assert np.array_equal(out[:, 0], out[:, 5], equal_nan=True)
    outputs = ce_outputs(genome, grid.reshape(-1, 3), compat=Compat(ce_network=True))
    assert np.array_equal(outputs.shape, (168, 6))


# --- ce_mutation (CE9, CE10, CE15) ---------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(scheme=SCHEMES, seed=st.integers(0, 2**32 - 1))
def test_original_ce_mutation_replaces_with_positive_weights_and_keeps_the_activations(
    scheme: Scheme, seed: int
) -> None:
    replaced = _mutate_scheme_original(scheme, MutationRates(0.0, 1.0, 0.2), np.random.default_rng(seed))
    assert replaced.division == scheme.division  # the division type never mutates
    assert all(0.0 <= p.weight <= 1.0 for p in replaced.products)  # U(0, 1), not U(-1, 1)
    for old, new in zip(scheme.products, replaced.products, strict=False):
        assert new.activation == old.activation  # the activations in use stay
    perturbed = _mutate_scheme_original(scheme, MutationRates(1.0, 0.0, 0.2), np.random.default_rng(seed))
    assert [(p.symbol, p.activation) for p in perturbed.products] == [
        (p.symbol, p.activation) for p in scheme.products
    ]  # the activation and symbol mutations had no effect
    unchanged = _mutate_scheme_original(scheme, MutationRates(0.0, 0.0, 0.2), np.random.default_rng(seed))
    assert unchanged == scheme


def test_the_fixed_ce_mutation_does_change_activations_and_divisions() -> None:
    scheme = _scheme((1, 0.3, "sin"), (2, 0.3, "sin"))
    rng = np.random.default_rng(0)
    changed = [_mutate_scheme(scheme, MutationRates(1.0, 0.0, 0.2), rng) for _ in range(20)]
    assert any(p.activation != "sin" for s in changed for p in s.products)
    flipped = [_mutate_scheme(scheme, MutationRates(0.0, 1.0, 0.2), rng) for _ in range(20)]
    assert any(s.division is Division.PARALLEL for s in flipped)


def test_original_ce_genomes_get_one_construction_mutation() -> None:
    def negative_share(compat: Compat) -> float:
        encoding = get_encoding("ce", compat=compat)
        rng = np.random.default_rng(3)
        weights = [
            p.weight for _ in range(200) for s in encoding.random_genome(rng).schemes for p in s.products
        ]
        return float(np.mean(np.array(weights) < 0))

    # U(-1, 1) at first; the construction mutation replaces half the schemes with U(0, 1) weights
    assert negative_share(Compat()) == pytest.approx(0.5, abs=0.05)
    assert negative_share(Compat(ce_mutation=True)) < 0.4
