"""Tests of the CPPN encoding (rem2d_mj/encodings/cppn.py) and the shared network growth (_network.py)."""

from __future__ import annotations

import json
import math
import random
import re
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from neat.genome import DefaultGenome
from neat.innovation import InnovationTracker
from neat.nn import FeedForwardNetwork

from rem2d_mj.blueprint import DEFAULT_LIMITS, Blueprint, Limits
from rem2d_mj.encodings import get_encoding
from rem2d_mj.encodings._network import develop_tree, query_grid
from rem2d_mj.encodings.cppn import (
    CppnEncoding,
    CppnGenome,
    _from_neat,
    _neat_params,
    _Network,
    _to_neat,
    network_outputs,
)
from rem2d_mj.encodings.templates import MutationRates, random_templates
from rem2d_mj.errors import GenomeError, Rem2dError
from rem2d_mj.modules import Site
from tests.encodings._helpers import deleter, roundtrip, setter
from tests.strategies import limit_choices, seeds

ZERO = MutationRates(controller=0.0, morphology=0.0, sigma=0.0)
PAPER = MutationRates(controller=0.02, morphology=0.02, sigma=0.2)  # Table 1, CPPN
EVOLVE = MutationRates(0.3, 0.3, 0.3)


def _evolved(seed: int, n: int = 10, rates: MutationRates = EVOLVE) -> CppnGenome:
    encoding = CppnEncoding()
    rng = np.random.default_rng(seed)
    genome = encoding.random_genome(rng)
    for _ in range(n):
        genome = encoding.mutate(genome, rates, rng)
    return genome


def _check_blueprint(blueprint: Blueprint, genome: CppnGenome, limits: Limits) -> None:
    assert isinstance(blueprint, Blueprint)
    assert len(blueprint) <= limits.max_modules
    assert blueprint.depth <= limits.max_depth
    root = blueprint[0]
    assert root.template == 0
    assert root.module == genome.templates[0].module
    assert root.controller == genome.templates[0].controller
    for node in blueprint.nodes[1:]:
        assert node.template is not None
        assert node.module == genome.templates[node.template].module
        assert abs(node.controller.offset) <= min(node.module.angle / 2, math.pi)


# --- beyond the contract (test_contract.py) -------------------------------------------------------


@settings(max_examples=15, deadline=None)
@given(seed=seeds, limits=limit_choices, n=st.integers(0, 30))
def test_developed_nodes_copy_their_templates(seed: int, limits: Limits, n: int) -> None:
    genome = _evolved(seed, n)
    _check_blueprint(CppnEncoding(limits).develop(genome), genome, limits)


def test_the_registry_builds_this_class() -> None:
    assert isinstance(get_encoding("cppn", Limits(3, 5)), CppnEncoding)


def test_global_random_state_is_left_alone() -> None:
    encoding = CppnEncoding()
    random.seed(123)
    state = random.getstate()
    genome = encoding.random_genome(np.random.default_rng(0))
    encoding.mutate(genome, MutationRates(1.0, 1.0, 0.5), np.random.default_rng(1))
    assert random.getstate() == state


# --- the neat genome ------------------------------------------------------------------------------


def test_random_genome_is_neats_initial_genome() -> None:
    genome = CppnEncoding().random_genome(np.random.default_rng(0))
    keys = [n.key for n in genome.nodes]
    assert keys == list(range(16))  # 6 outputs, then 10 hidden nodes
    assert len(genome.connections) == 54  # half of 3*10 + 10*6 + 3*6
    assert all(n.activation == "sin" and n.aggregation == "sum" for n in genome.nodes)
    assert all(-1.0 <= n.bias <= 0.5 and -1.0 <= n.response <= 1.0 for n in genome.nodes)
    assert all(-1.0 <= c.weight <= 1.0 and c.enabled for c in genome.connections)
    assert sorted(c.innovation for c in genome.connections) == list(range(1, 55))


def test_structural_mutation_changes_the_network() -> None:
    encoding = CppnEncoding()
    grid = query_grid(8).reshape(-1, 3)
    added = changed = 0
    for seed in range(20):
        genome = encoding.random_genome(np.random.default_rng(seed))
        child = encoding.mutate(
            genome, MutationRates(controller=0.0, morphology=1.0, sigma=0.0), np.random.default_rng(seed)
        )
        old = {c.key for c in genome.connections}
        new = {c.key for c in child.connections}
        assert new != old
        added += bool(new - old)
        changed += not np.allclose(
            network_outputs(genome, grid), network_outputs(child, grid), equal_nan=True
        )
    assert added >= 15  # conn_add fires every time (it fails only on a duplicate or a cycle)
    assert changed >= 15


def test_neats_connection_add_changes_the_network() -> None:
    grid = query_grid(8).reshape(-1, 3)
    config = DefaultGenome.parse_config(dict(_neat_params(ZERO), conn_add_prob="1.0"))
    changed = 0
    state = random.getstate()
    for seed in range(10):
        genome = CppnEncoding().random_genome(np.random.default_rng(seed))
        neat_genome = _to_neat(genome)
        config.innovation_tracker = InnovationTracker(max(c.innovation for c in genome.connections))
        random.seed(seed)
        neat_genome.mutate(config)
        random.setstate(state)
        child = _from_neat(neat_genome, genome.templates)
        new = {c.key for c in child.connections} - {c.key for c in genome.connections}
        assert len(child.connections) == len(genome.connections) + len(new)
        if new:
            assert [c.innovation for c in child.connections][-1] == 55
            changed += not np.array_equal(network_outputs(genome, grid), network_outputs(child, grid))
    assert changed >= 5


def test_new_genes_after_json_do_not_collide() -> None:
    encoding = CppnEncoding()
    genome = roundtrip(encoding, _evolved(2, n=20, rates=MutationRates(0.5, 0.5, 0.5)))
    rng = np.random.default_rng(0)
    for _ in range(30):
        genome = roundtrip(encoding, encoding.mutate(genome, MutationRates(0.0, 1.0, 0.1), rng))
        keys = [n.key for n in genome.nodes]
        innovations = [c.innovation for c in genome.connections]
        assert len(set(keys)) == len(keys)
        assert len(set(innovations)) == len(innovations)
        assert len({c.key for c in genome.connections}) == len(genome.connections)


def test_controller_rate_changes_parameters_not_topology() -> None:
    encoding = CppnEncoding()
    genome = encoding.random_genome(np.random.default_rng(5))
    child = encoding.mutate(
        genome, MutationRates(controller=1.0, morphology=0.0, sigma=0.3), np.random.default_rng(5)
    )
    assert [n.key for n in child.nodes] == [n.key for n in genome.nodes]
    assert [c.key for c in child.connections] == [c.key for c in genome.connections]
    assert any(a.activation != b.activation for a, b in zip(genome.nodes, child.nodes, strict=False))
    assert all(a.weight != b.weight for a, b in zip(genome.connections, child.connections, strict=False))
    assert [t.module for t in child.templates] == [t.module for t in genome.templates]


@pytest.mark.parametrize("seed", range(4))
def test_network_outputs_match_neats_feed_forward_network(seed: int) -> None:
    genome = _evolved(seed, n=15, rates=MutationRates(0.4, 0.4, 0.4))
    config = DefaultGenome.parse_config(_neat_params(ZERO))
    network = FeedForwardNetwork.create(_to_neat(genome), SimpleNamespace(genome_config=config))
    inputs = np.random.default_rng(seed).uniform(-1.0, 1.0, (50, 3))
    expected = np.array([network.activate(list(row)) for row in inputs])
    assert network_outputs(genome, inputs) == pytest.approx(expected, rel=1e-12, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=seeds, n=st.integers(0, 40))
def test_the_evaluation_order_is_neats_create(seed: int, n: int) -> None:
    # _Network keeps neat's create per topology: its nodes, order, values and links are create's
    genome = _evolved(seed, n=n, rates=MutationRates(0.5, 0.5, 0.5))
    config = DefaultGenome.parse_config(_neat_params(ZERO))
    created = FeedForwardNetwork.create(_to_neat(genome), SimpleNamespace(genome_config=config))
    activation = {node.key: node.activation for node in genome.nodes}
    expected = [
        (node, activation[node], bias, response, tuple(links))
        for node, _, _, bias, response, links in created.node_evals
    ]
    assert _Network(genome, config).evals == expected
    assert _Network(genome, config).evals == expected  # from the kept order


def test_network_outputs_checks_the_input_shape() -> None:
    genome = CppnEncoding().random_genome(np.random.default_rng(0))
    assert network_outputs(genome, np.zeros((4, 3))).shape == (4, 6)
    with pytest.raises(Rem2dError, match=r"inputs: expected an array of shape \(n, 3\)"):
        network_outputs(genome, np.zeros((4, 2)))


def test_random_genomes_are_not_all_single_modules() -> None:
    encoding = CppnEncoding()
    sizes = np.array(
        [len(encoding.develop(encoding.random_genome(np.random.default_rng(s)))) for s in range(1000)]
    )
    assert (sizes == 1).mean() < 0.6
    assert (sizes > 1).sum() > 300
    assert sizes.max() == DEFAULT_LIMITS.max_modules


def test_describe() -> None:
    encoding = CppnEncoding()
    text = encoding.describe(encoding.random_genome(np.random.default_rng(0)))
    assert re.fullmatch(r"cppn: 10 hidden nodes, 54/54 connections enabled; \d+ modules, depth \d", text)


# --- JSON errors ----------------------------------------------------------------------------------


BAD_CPPN = [
    ("network missing", deleter(("network",)), "cppn.network: expected an object"),
    ("nodes", setter(("network", "nodes"), {}), "cppn.network.nodes: expected a list"),
    (
        "bias",
        setter(("network", "nodes", 3, "bias"), 0.7),
        "cppn.network.nodes[3].bias: 0.7 is outside [-1, 0.5]",
    ),
    (
        "response type",
        setter(("network", "nodes", 0, "response"), "1"),
        "cppn.network.nodes[0].response: expected a finite number",
    ),
    ("activation", setter(("network", "nodes", 1, "activation"), "sinn"), "cppn.network.nodes[1].activation"),
    (
        "aggregation",
        setter(("network", "nodes", 1, "aggregation"), "max"),
        "cppn.network.nodes[1].aggregation",
    ),
    ("node key", deleter(("network", "nodes", 2, "key")), "cppn.network.nodes[2].key: missing"),
    (
        "duplicate node",
        setter(("network", "nodes", 7, "key"), 6),
        "cppn.network.nodes[7].key: node 6 appears twice",
    ),
    ("missing output", deleter(("network", "nodes", 5)), "cppn.network.nodes: output node 5 is missing"),
    ("weight", setter(("network", "connections", 0, "weight"), -1.5), "cppn.network.connections[0].weight"),
    (
        "enabled",
        setter(("network", "connections", 0, "enabled"), 1),
        "cppn.network.connections[0].enabled: expected true or false",
    ),
    (
        "key shape",
        setter(("network", "connections", 0, "key"), [1]),
        "cppn.network.connections[0].key: expected [source, target]",
    ),
    (
        "unknown target",
        setter(("network", "connections", 0, "key"), [-1, 99]),
        "cppn.network.connections[0].key: target 99",
    ),
    (
        "output as source",
        setter(("network", "connections", 0, "key"), [0, 7]),
        "cppn.network.connections[0].key: source 0",
    ),
    (
        "innovation",
        setter(("network", "connections", 0, "innovation"), -3),
        "cppn.network.connections[0].innovation",
    ),
    ("templates", setter(("templates",), []),
     "cppn.templates: expected a list of 8 templates, got a list of 0"),
    (
        "template kind",
        lambda d: d["templates"].__setitem__(0, d["templates"][4]),
        "cppn.templates[0].module.type",
    ),
    ("template width", setter(("templates", 1, "module", "width"), 3.0), "cppn.templates[1].module.width"),
]


@pytest.mark.parametrize(("label", "edit", "message"), BAD_CPPN, ids=[b[0] for b in BAD_CPPN])
def test_bad_json_names_the_field(label: str, edit: Any, message: str) -> None:
    encoding = CppnEncoding()
    data = json.loads(json.dumps(encoding.to_json(encoding.random_genome(np.random.default_rng(0)))))
    edit(data)
    with pytest.raises(GenomeError, match=re.escape(message)):
        encoding.from_json(data)


def test_bad_json_rejects_duplicates_and_cycles() -> None:
    encoding = CppnEncoding()
    data = encoding.to_json(encoding.random_genome(np.random.default_rng(0)))
    nodes, connections = data["network"]["nodes"], data["network"]["connections"]

    def parse(extra: list[dict[str, Any]]) -> None:
        encoding.from_json(dict(data, network={"nodes": nodes, "connections": connections + extra}))

    with pytest.raises(
        GenomeError, match=r"cppn\.network\.connections\[54\]\.key: connection .* appears twice"
    ):
        parse([dict(connections[0], innovation=999)])
    link = {"weight": 0.1, "enabled": True, "innovation": 900}
    with pytest.raises(GenomeError, match=r"connections\[54\]\.key: connection \[6, 6\] closes a cycle"):
        parse([dict(link, key=[6, 6])])
    # the initial genome has no hidden-to-hidden connections, so 7 -> 8 is new and 8 -> 7 closes a loop
    with pytest.raises(GenomeError, match=r"connections\[55\]\.key: connection \[8, 7\] closes a cycle"):
        parse([dict(link, key=[7, 8]), dict(link, key=[8, 7])])


# --- shared growth (_network.develop_tree) ----------------------------------------------------------


def _constant(*outputs: float) -> Any:
    row = np.array(outputs, dtype=np.float64)

    def network(inputs: np.ndarray) -> np.ndarray:
        return np.tile(row, (len(inputs), 1))

    return network


TEMPLATES = random_templates(np.random.default_rng(0))


def test_growth_is_breadth_first_and_stops_at_max_modules() -> None:
    blueprint = develop_tree(_constant(1.0, -1.0, 0.0, 0.0, 0.0, 0.0), TEMPLATES, DEFAULT_LIMITS)
    assert len(blueprint) == 20
    depths = sorted(blueprint.node_depth(i) for i in range(20))
    assert depths == [1] + [2] * 3 + [3] * 9 + [4] * 7  # the 4th level is cut after 7 nodes
    # the 7 level-4 nodes hang from the first three level-3 nodes, in creation order: 3, 3, 1
    level3 = [i for i in range(20) if blueprint.node_depth(i) == 3]
    assert [len(blueprint.children(i)) for i in level3] == [3, 3, 1, 0, 0, 0, 0, 0, 0]
    assert all(blueprint[i].template == 0 for i in range(20))


def test_growth_stops_at_max_depth() -> None:
    blueprint = develop_tree(_constant(1.0, 1.0, 0.0, 0.0, 0.0, 0.0), TEMPLATES, Limits(3, 64))
    assert len(blueprint) == 13 and blueprint.depth == 3
    assert develop_tree(_constant(1.0, 1.0, 0, 0, 0, 0), TEMPLATES, Limits(1, 20)).nodes == (blueprint[0],)


def test_express_threshold_is_strict() -> None:
    assert len(develop_tree(_constant(0.5, 0, 0, 0, 0, 0), TEMPLATES, DEFAULT_LIMITS)) == 1
    assert len(develop_tree(_constant(np.nan, 0, 0, 0, 0, 0), TEMPLATES, DEFAULT_LIMITS)) == 1
    assert len(develop_tree(_constant(0.5000001, 0, 0, 0, 0, 0), TEMPLATES, DEFAULT_LIMITS)) == 20


@pytest.mark.parametrize(
    ("o1", "template"),
    [(-1.0, 0), (-5.0, 0), (-0.75, 1), (0.0, 4), (0.74, 6), (0.75, 7), (1.0, 7), (9.0, 7), (np.nan, 4)],
)
def test_template_choice(o1: float, template: int) -> None:
    blueprint = develop_tree(_constant(1.0, o1, 0, 0, 0, 0), TEMPLATES, Limits(2, 20))
    assert [n.template for n in blueprint.nodes[1:]] == [template] * 3
    assert all(n.module == TEMPLATES[template].module for n in blueprint.nodes[1:])


def test_controller_outputs() -> None:
    blueprint = develop_tree(_constant(1.0, 1.0, -1.0, 2.0, 0.5, 1.0), TEMPLATES, Limits(2, 20))
    child = blueprint[1]
    assert child.controller.amplitude == 0.0
    assert child.controller.phase == 1.0
    assert child.controller.frequency == 2.5
    assert child.controller.offset == min(TEMPLATES[7].module.angle / 2, math.pi)
    other = develop_tree(_constant(1.0, 1.0, 1.0, -0.5, -1.0, -0.01), TEMPLATES, Limits(2, 20))[1].controller
    assert (other.amplitude, other.phase, other.frequency) == (1.0, -0.5, -5.0)
    assert other.offset == pytest.approx(-0.01 * math.pi)


def test_query_inputs() -> None:
    seen: list[np.ndarray] = []

    def network(inputs: np.ndarray) -> np.ndarray:
        seen.append(inputs.copy())
        # express only at the root's right site
        out = np.zeros((len(inputs), 6))
        out[:, 0] = np.where((inputs[:, 0] == 1.0) & (inputs[:, 1] == -1.0) & (inputs[:, 2] == 1.0), 1.0, 0.0)
        return out

    blueprint = develop_tree(network, TEMPLATES, DEFAULT_LIMITS)
    assert len(blueprint) == 2 and blueprint[1].site is Site.RIGHT
    (inputs,) = seen
    grid = inputs.reshape(7, 8, 3, 3)
    assert grid[:, 0, 0, 0] == pytest.approx(1 - 2 * np.arange(7) / 7)
    assert grid[0, :, 0, 1] == pytest.approx(-1 + 2 * np.arange(8) / 7)
    assert grid[0, 0, :, 2].tolist() == [-1.0, 1.0, 0.0]  # left, right, top


def test_network_is_evaluated_once_per_development() -> None:
    calls = []

    def network(inputs: np.ndarray) -> np.ndarray:
        calls.append(len(inputs))
        return np.ones((len(inputs), 6))

    develop_tree(network, TEMPLATES, DEFAULT_LIMITS)
    assert calls == [7 * 8 * 3]


def test_paper_rates_keep_developing() -> None:
    encoding = CppnEncoding()
    rng = np.random.default_rng(11)
    genome = encoding.random_genome(rng)
    for _ in range(100):
        genome = encoding.mutate(genome, PAPER, rng)
    _check_blueprint(encoding.develop(genome), genome, DEFAULT_LIMITS)
