"""Tests of the cellular encoding (rem2d_mj/encodings/cellular.py)."""

from __future__ import annotations

import json
import math
import re
import warnings
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rem2d_mj.blueprint import DEFAULT_LIMITS, Blueprint, Limits
from rem2d_mj.encodings import get_encoding
from rem2d_mj.encodings._activations import ACTIVATIONS, activate
from rem2d_mj.encodings._network import query_grid
from rem2d_mj.encodings.cellular import (
    MAX_CELLS,
    N_SCHEMES,
    CellularEncoding,
    CellularGenome,
    Division,
    Product,
    Scheme,
    _CellNetwork,
    _Growth,
    _topological_order,
    network_outputs,
)
from rem2d_mj.encodings.templates import MutationRates, random_templates
from rem2d_mj.errors import GenomeError, Rem2dError
from tests.encodings._helpers import deleter, setter
from tests.strategies import limit_choices, seeds

PAPER = MutationRates(controller=0.08, morphology=0.08, sigma=0.2)  # Table 1, CE
TEMPLATES = random_templates(np.random.default_rng(0))
X = np.array([[0.1, 0.2, 0.3], [-0.7, 0.4, -1.0]])  # (depth, template, site sign) rows


def _one(symbol: int, weight: float = 1.0, activation: str = "identity") -> Scheme:
    return Scheme((Product(symbol, weight, activation),), Division.SEQUENTIAL)


def _two(division: Division, first: tuple[int, float, str], second: tuple[int, float, str]) -> Scheme:
    return Scheme((Product(*first), Product(*second)), division)


def _genome(*schemes: Scheme) -> CellularGenome:
    """A genome whose first schemes are given; the rest keep a cell as it is."""
    padding = tuple(_one(i) for i in range(len(schemes), N_SCHEMES))
    return CellularGenome(tuple(schemes) + padding, TEMPLATES)


def _check_blueprint(blueprint: Blueprint, genome: CellularGenome, limits: Limits) -> None:
    assert isinstance(blueprint, Blueprint)
    assert len(blueprint) <= limits.max_modules
    assert blueprint.depth <= limits.max_depth
    assert blueprint[0].template == 0 and blueprint[0].module == genome.templates[0].module
    for node in blueprint.nodes[1:]:
        assert node.template is not None and node.module == genome.templates[node.template].module
        assert abs(node.controller.offset) <= min(node.module.angle / 2, math.pi)


def _check_network(genome: CellularGenome) -> None:
    growth = _Growth(genome.schemes).run()
    cells = growth.cells
    assert 1 <= len(cells) <= MAX_CELLS
    for index, cell in enumerate(cells):
        assert cell.inputs and cell.outputs
        assert all(link.target == index for link in cell.inputs)
        assert all(link.source == index for link in cell.outputs)
    assert all(link.source == -1 for link in growth.input_links)
    assert all(link.target == -2 for link in growth.output_links)
    assert sorted(_topological_order(cells)) == list(range(len(cells)))  # acyclic


# --- beyond the contract (test_contract.py) -------------------------------------------------------


@settings(max_examples=15, deadline=None)
@given(seed=seeds, limits=limit_choices, n=st.integers(0, 30))
def test_developed_nodes_copy_their_templates_and_networks_stay_well_formed(
    seed: int, limits: Limits, n: int
) -> None:
    encoding = CellularEncoding()
    rng = np.random.default_rng(seed)
    genome = encoding.random_genome(rng)
    for _ in range(n):
        genome = encoding.mutate(genome, MutationRates(0.3, 0.3, 0.3), rng)
    _check_network(genome)
    _check_blueprint(CellularEncoding(limits).develop(genome), genome, limits)


def _per_link_outputs(network: _CellNetwork, inputs: np.ndarray) -> np.ndarray:
    # the network evaluated link by link, every link's signal computed on its own
    x = inputs.T
    activity: list[np.ndarray] = []
    with np.errstate(all="ignore"):
        for channels, links in zip(network.inputs, network.links, strict=True):
            net = np.zeros((network.n_passes, len(inputs)))
            for ch in channels:
                net = net + x[ch]
            for source, weight in links:
                net = net + activate(network.activations[source], activity[source] * weight)
            activity.append(np.cumsum(net, axis=0) if network.n_passes > 1 else net)
        arriving = [
            activate(network.activations[source], activity[source] * weight)[p]
            for p in range(network.n_passes)
            for source, weight in network.outputs
        ]
        out = np.zeros((len(inputs), network.n_out))
        for i, value in enumerate(arriving[: max(network.n_out, len(network.outputs))]):
            out[:, i % network.n_out] += value
    return out


@settings(max_examples=40, deadline=None)
@given(seed=seeds, n=st.integers(0, 30))
def test_network_computes_each_signal_once_with_the_per_link_result(seed: int, n: int) -> None:
    # the network evaluates a (source, weight) signal once however many links carry it
    encoding = CellularEncoding()
    rng = np.random.default_rng(seed)
    genome = encoding.random_genome(rng)
    for _ in range(n):
        genome = encoding.mutate(genome, MutationRates(0.3, 0.3, 0.3), rng)
    network = _CellNetwork(genome)
    inputs = np.concatenate([query_grid(8).reshape(-1, 3), rng.uniform(-3.0, 3.0, (20, 3))])
    assert network(inputs).tobytes() == _per_link_outputs(network, inputs).tobytes()
    # growth gives all of a cell's outgoing links one weight; links of one source that differ in
    # weight (or only in the sign of a zero weight) carry different signals
    seen: set[int] = set()
    links = []
    for cell in network.links:
        doctored = []
        for source, weight in cell:
            if source in seen:  # a later link of this source: another weight
                weight = -0.0 if weight == 0.0 else weight * 1.25
            seen.add(source)
            doctored.append((source, weight))
        links.append(tuple(doctored))
    network.links = tuple(links)
    assert network(inputs).tobytes() == _per_link_outputs(network, inputs).tobytes()


def test_the_registry_builds_this_class() -> None:
    assert isinstance(get_encoding("ce", Limits(3, 5)), CellularEncoding)


def test_random_genome_distribution() -> None:
    encoding = CellularEncoding()
    schemes = [s for seed in range(200) for s in encoding.random_genome(np.random.default_rng(seed)).schemes]
    products = [p for s in schemes for p in s.products]
    assert {len(s.products) for s in schemes} == {1, 2}
    assert {s.division for s in schemes} == set(Division)
    assert {p.symbol for p in products} == set(range(N_SCHEMES))
    assert {p.activation for p in products} == set(ACTIVATIONS)
    weights = np.array([p.weight for p in products])
    assert weights.min() < -0.9 and weights.max() > 0.9 and np.all(np.abs(weights) <= 1.0)


def test_random_genomes_are_not_all_single_modules() -> None:
    encoding = CellularEncoding()
    sizes = np.array(
        [len(encoding.develop(encoding.random_genome(np.random.default_rng(s)))) for s in range(1000)]
    )
    assert (sizes == 1).mean() < 0.7
    assert (sizes > 1).sum() > 300
    assert sizes.max() == DEFAULT_LIMITS.max_modules


def test_describe() -> None:
    encoding = CellularEncoding()
    text = encoding.describe(encoding.random_genome(np.random.default_rng(0)))
    assert re.fullmatch(
        r"ce: \d+ parallel, \d+ sequential, \d+ one-product schemes; \d+ cells; \d+ modules, depth \d", text
    )


# --- mutation -------------------------------------------------------------------------------------


def test_controller_rate_changes_weights_and_activations_only() -> None:
    encoding = CellularEncoding()
    genome = encoding.random_genome(np.random.default_rng(2))
    child = encoding.mutate(
        genome, MutationRates(controller=1.0, morphology=0.0, sigma=0.3), np.random.default_rng(2)
    )
    for old, new in zip(genome.schemes, child.schemes, strict=False):
        assert new.division == old.division
        assert [p.symbol for p in new.products] == [p.symbol for p in old.products]
        for a, b in zip(old.products, new.products, strict=False):
            assert b.activation != a.activation  # rate 1 always picks another one
            assert b.weight != a.weight
            assert -1.0 <= b.weight <= 1.0
    assert [t.module for t in child.templates] == [t.module for t in genome.templates]


def test_weight_mutation_is_centred_on_the_weight() -> None:
    encoding = CellularEncoding()
    genome = _genome(*(_one(0, weight=0.5) for _ in range(N_SCHEMES)))
    rates = MutationRates(controller=1.0, morphology=0.0, sigma=0.05)
    rng = np.random.default_rng(0)
    weights = np.array(
        [s.products[0].weight for _ in range(50) for s in encoding.mutate(genome, rates, rng).schemes]
    )
    assert abs(weights.mean() - 0.5) < 0.01  # w + N(0, sigma), not w + N(w, sigma)
    assert 0.04 < weights.std() < 0.06


def test_morphological_rate_flips_divisions_and_replaces_products() -> None:
    encoding = CellularEncoding()
    genome = encoding.random_genome(np.random.default_rng(3))
    child = encoding.mutate(
        genome, MutationRates(controller=0.0, morphology=1.0, sigma=0.0), np.random.default_rng(3)
    )
    assert all(a.division != b.division for a, b in zip(genome.schemes, child.schemes, strict=False))
    assert sum(a.products != b.products for a, b in zip(genome.schemes, child.schemes, strict=False)) >= 8


def test_symbols_change_in_place() -> None:
    encoding = CellularEncoding()
    rng = np.random.default_rng(4)
    genome = encoding.random_genome(rng)
    rates = MutationRates(controller=0.0, morphology=0.3, sigma=0.0)
    in_place = 0
    for _ in range(30):
        child = encoding.mutate(genome, rates, rng)
        for old, new in zip(genome.schemes, child.schemes, strict=False):
            same_rest = [(p.weight, p.activation) for p in old.products] == [
                (p.weight, p.activation) for p in new.products
            ]
            changed = sum(a.symbol != b.symbol for a, b in zip(old.products, new.products, strict=False))
            if same_rest and changed:
                assert changed == 1
                in_place += 1
        genome = child
    assert in_place > 10


# --- development ----------------------------------------------------------------------------------


def test_a_single_cell_sees_all_inputs_and_echoes() -> None:
    genome = _genome(_one(0, weight=0.5))
    u = X.sum(axis=1)  # one input link carries all three inputs
    expected = 0.5 * u[:, None] * np.arange(1, 7)  # passes 1..6: the activity integrates
    assert network_outputs(genome, X) == pytest.approx(expected)
    assert "1 cells" in CellularEncoding().describe(genome)


def test_sequential_division_chains_cells() -> None:
    genome = _genome(
        _two(Division.SEQUENTIAL, (1, 0.5, "identity"), (1, -0.25, "identity")), _one(1, weight=0.8)
    )
    u = X.sum(axis=1)
    triangular = np.array([1, 3, 6, 10, 15, 21])  # the second cell integrates the first one's ramp
    assert network_outputs(genome, X) == pytest.approx(0.64 * u[:, None] * triangular)


def test_parallel_division_splits_the_inputs() -> None:
    genome = _genome(
        _two(Division.PARALLEL, (1, 0.5, "identity"), (1, -0.25, "identity")), _one(1, weight=0.8)
    )
    sign, rest = X[:, 2], X[:, 0] + X[:, 1]  # input link 0: the site sign; link 1: the other two
    expected = 0.8 * np.stack([sign, rest, 2 * sign, 2 * rest, 3 * sign, 3 * rest], axis=1)
    assert network_outputs(genome, X) == pytest.approx(expected)


def test_many_output_links_are_dealt_round_robin() -> None:
    # each parallel division doubles the cells, all side by side, until the 50-cell cap
    genome = _genome(_two(Division.PARALLEL, (0, 0.5, "identity"), (0, 0.5, "identity")))
    assert "50 cells" in CellularEncoding().describe(genome)
    x0, x1, x2 = X.T
    # cell k has input link k (carrying site sign, depth, template in turn) and output link k
    expected = 0.5 * np.stack([9 * x2, 9 * x0, 8 * x1, 8 * x2, 8 * x0, 8 * x1], axis=1)
    assert network_outputs(genome, X) == pytest.approx(expected)


def test_activation_is_applied_to_activity_times_weight() -> None:
    genome = _genome(_one(0, weight=0.5, activation="sin"))
    u = X.sum(axis=1)[:, None]
    expected = np.sin(5 * 0.5 * u * np.arange(1, 7))
    assert network_outputs(genome, X) == pytest.approx(expected)


def test_sequential_division_moves_every_outgoing_link() -> None:
    schemes = _genome(
        _two(Division.SEQUENTIAL, (1, 1.0, "identity"), (2, 1.0, "identity")),  # 0: cell -> new -> out
        _two(Division.SEQUENTIAL, (3, 0.3, "identity"), (3, 0.7, "identity")),  # 1
        _two(Division.PARALLEL, (3, 1.0, "identity"), (3, 1.0, "identity")),  # 2
    ).schemes
    growth = _Growth(schemes)
    growth._rewrite(0)  # cell 0 (symbol 1) -> cell 1 (symbol 2) -> out
    growth._rewrite(1)  # cell 1 and cell 2 side by side: cell 0 now has two outgoing links
    assert [link.target for link in growth.cells[0].outputs] == [1, 2]
    growth._rewrite(0)  # sequential: cell 3 takes over both links
    cells = growth.cells
    assert [(link.target, link.weight) for link in cells[0].outputs] == [(3, 0.3)]
    assert [(link.target, link.weight) for link in cells[3].outputs] == [(1, 0.7), (2, 0.7)]
    assert [link.source for link in cells[1].inputs] == [3] and [link.source for link in cells[2].inputs] == [
        3
    ]
    assert cells[3].inputs == cells[0].outputs


def test_development_stops_at_the_cell_cap() -> None:
    genome = _genome(_two(Division.PARALLEL, (0, 0.5, "sin"), (0, -0.5, "tanh")))
    assert len(_Growth(genome.schemes).run().cells) == MAX_CELLS


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_random_networks_are_well_formed(seed: int) -> None:
    genome = CellularEncoding().random_genome(np.random.default_rng(seed))
    _check_network(genome)
    outputs = network_outputs(genome, np.random.default_rng(seed).uniform(-1, 1, (20, 3)))
    assert outputs.shape == (20, 6)


def test_network_outputs_checks_the_input_shape() -> None:
    genome = CellularEncoding().random_genome(np.random.default_rng(0))
    with pytest.raises(Rem2dError, match=r"inputs: expected an array of shape \(n, 3\)"):
        network_outputs(genome, np.zeros(3))


def test_paper_rates_keep_developing() -> None:
    encoding = CellularEncoding()
    rng = np.random.default_rng(11)
    genome = encoding.random_genome(rng)
    for _ in range(100):
        genome = encoding.mutate(genome, PAPER, rng)
    _check_network(genome)
    _check_blueprint(encoding.develop(genome), genome, DEFAULT_LIMITS)


# --- JSON errors ----------------------------------------------------------------------------------


BAD_CE = [
    ("schemes count", lambda d: d["schemes"].pop(),
     "ce.schemes: expected a list of 10 schemes, got a list of 9"),
    ("schemes type", setter(("schemes",), "x"), "ce.schemes: expected a list"),
    ("division", setter(("schemes", 2, "division"), "paralel"), "ce.schemes[2].division"),
    (
        "no products",
        setter(("schemes", 3, "products"), []),
        "ce.schemes[3].products: expected 1 to 2 products, got 0",
    ),
    (
        "three products",
        lambda d: d["schemes"][3]["products"].extend([d["schemes"][0]["products"][0]] * 2),
        "ce.schemes[3].products: expected 1 to 2",
    ),
    (
        "symbol range",
        setter(("schemes", 4, "products", 0, "symbol"), 10),
        "ce.schemes[4].products[0].symbol: 10 is outside [0, 9]",
    ),
    (
        "symbol type",
        setter(("schemes", 4, "products", 0, "symbol"), 1.0),
        "ce.schemes[4].products[0].symbol: expected an int",
    ),
    (
        "weight",
        setter(("schemes", 5, "products", 0, "weight"), 2.0),
        "ce.schemes[5].products[0].weight: 2.0 is outside [-1, 1]",
    ),
    (
        "weight missing",
        deleter(("schemes", 5, "products", 0, "weight")),
        "ce.schemes[5].products[0].weight: missing",
    ),
    ("activation", setter(("schemes", 6, "products", 0, "activation"), "tanhh"), "did you mean 'tanh'?"),
    (
        "product key",
        setter(("schemes", 6, "products", 0, "threshold"), 0.5),
        "ce.schemes[6].products[0]: unknown key 'threshold'",
    ),
    ("templates", deleter(("templates",)), "ce.templates: expected a list"),
    (
        "template offset",
        setter(("templates", 2, "controller", "offset"), 3.0),
        "ce.templates[2].controller.offset",
    ),
]


@pytest.mark.parametrize(("label", "edit", "message"), BAD_CE, ids=[b[0] for b in BAD_CE])
def test_bad_json_names_the_field(label: str, edit: Any, message: str) -> None:
    encoding = CellularEncoding()
    data = json.loads(json.dumps(encoding.to_json(encoding.random_genome(np.random.default_rng(0)))))
    edit(data)
    with pytest.raises(GenomeError, match=re.escape(message)):
        encoding.from_json(data)


def test_overflowing_networks_give_nan_outputs_without_a_warning() -> None:
    # inputs of ±1e308 overflow some networks to inf and -inf, which meet in one output (NaN, read
    # as 0 by the decoding); that must not leak numpy's RuntimeWarning into a run's output. With
    # these genomes the last accumulation once ran outside the errstate block and warned.
    encoding = CellularEncoding()
    extreme = np.array([[1e308, -1e308, 1.0], [-1e308, 1e308, 1.0], [1e308, 1e308, -1e308]])
    nan_seen = False
    for seed in (1, 3, 7):
        rng = np.random.default_rng(seed)
        genome = encoding.random_genome(rng)
        for _ in range(5):
            genome = encoding.mutate(genome, MutationRates(1.0, 1.0), rng)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            out = network_outputs(genome, extreme)
        nan_seen |= bool(np.isnan(out).any())
    assert nan_seen
