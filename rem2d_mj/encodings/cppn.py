"""CPPN encoding: a neat-python genome is the generator network (paper, "CPPN").

A :class:`CppnGenome` holds a neat-python 2.0 ``DefaultGenome`` in an immutable form (its node and
connection genes as frozen records) and the 8 template modules. There is no NEAT population,
speciation or crossover, as in the original: new genomes come from neat's own ``configure_new``
and variation from neat's own ``DefaultGenome.mutate``, on a genome configuration built in code:

* 3 inputs (keys -1, -2, -3), 6 outputs (keys 0-5), 10 hidden nodes to start with, feed-forward,
  initial connection ``partial_direct 0.5`` (half of the 108 possible input-hidden, hidden-output
  and input-output connections);
* activations ``abs clamped cube exp gauss hat identity inv log relu sigmoid sin softplus square
  tanh`` (default ``sin``), aggregation ``sum``;
* bias ``N(0.3, 0.3)`` clamped to ``[-1, 0.5]``, response ``N(0.3, 0.3)`` in ``[-1, 1]``, weight
  ``N(0.4, 0.3)`` in ``[-1, 1]`` (the original's config).

Mutation maps the paper's rates onto neat's (as the original did):

| neat parameter | set to |
|---|---|
| ``conn_add_prob``, ``conn_delete_prob``, ``node_add_prob``, ``node_delete_prob`` | morphological rate M |
| ``bias_replace_rate``, ``response_replace_rate`` | M |
| ``activation_mutate_rate``, ``weight_mutate_rate``, ``weight_replace_rate`` | controller rate C |
| ``bias_mutate_rate``, ``response_mutate_rate`` | C |
| ``weight_mutate_power``, ``bias_mutate_power``, ``response_mutate_power`` | sigma |

then every template is mutated (shape at M, controller at C). The network is evaluated as neat's
``FeedForwardNetwork`` does (``act(bias + response * sum(w x))``), vectorised with numpy, and grown
into a blueprint by :func:`rem2d_mj.encodings._network.develop_tree`.

Compatibility switches (:mod:`rem2d_mj.encodings.compat`): ``network_outputs`` gives the
network the original's 10 outputs (keys 0-9, of which 9 are read; P4: 80 of 160 initial
connections) and its output layout (G2-G6, see :mod:`rem2d_mj.encodings._network`);
``cppn_evaluation`` evaluates it as neat-python 0.92 did (P6): a node is computed only when it has
an enabled input connection and every one of them comes from an input or a computed node, and an
output that is not computed reads 0.0 (neat 2.0 computes a node without inputs as ``act(bias)``).

neat-python draws from Python's global ``random``; every call seeds it from the ``rng`` passed in
and restores its previous state afterwards, so the same seed gives the same genome and the global
state is left alone. Because of that (and the genome configuration it reuses), ``random_genome``
and ``mutate`` are not thread-safe; use processes to run them in parallel. ``develop`` is.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from neat.genes import DefaultConnectionGene, DefaultNodeGene
from neat.genome import DefaultGenome, DefaultGenomeConfig
from neat.graphs import creates_cycle, feed_forward_layers
from neat.innovation import InnovationTracker
from numpy.typing import NDArray

from rem2d_mj.blueprint import DEFAULT_LIMITS, Blueprint, Limits
from rem2d_mj.encodings._activations import ACTIVATIONS, activate
from rem2d_mj.encodings._json import (
    check_genome_head,
    expect_list,
    expect_mapping,
    parse_bool,
    parse_choice,
    parse_int,
    parse_number,
    templates_from_json,
    templates_to_json,
)
from rem2d_mj.encodings._network import (
    N_INPUTS,
    N_OUTPUTS,
    check_inputs,
    develop_tree,
)
from rem2d_mj.encodings.compat import Compat
from rem2d_mj.encodings.templates import (
    MutationRates,
    Template,
    TemplateSource,
    mutate_templates,
)
from rem2d_mj.errors import GenomeError

__all__ = ["CPPN_VERSION", "CppnConnection", "CppnEncoding", "CppnGenome", "CppnNode", "network_outputs"]

CPPN_VERSION = 1
N_HIDDEN = 10  # initial hidden nodes (the original's num_hidden)
INITIAL_CONNECTION = "partial_direct 0.5"
DEFAULT_ACTIVATION = "sin"
AGGREGATION = "sum"  # the only aggregation (the original's options), so it never mutates
BIAS_INIT = (0.3, 0.3)  # mean, standard deviation
BIAS_RANGE = (-1.0, 0.5)
RESPONSE_INIT = (0.3, 0.3)
RESPONSE_RANGE = (-1.0, 1.0)
WEIGHT_INIT = (0.4, 0.3)
WEIGHT_RANGE = (-1.0, 1.0)
N_ORIGINAL_CPPN_OUTPUTS = 10  # compat network_outputs: the original declared 10 (read 9)
INPUT_KEYS = tuple(-i - 1 for i in range(N_INPUTS))  # neat's convention: -1, -2, -3
OUTPUT_KEYS = tuple(range(N_OUTPUTS))  # neat's convention: 0 … 5
GENOME_KEY = 0  # neat wants a key per genome; ours never matters
MAX_CACHED_CONFIGS = 64  # genome configurations kept per encoding, one per (M, C, sigma)
MAX_KEY = 2**62  # bound for node keys and innovation numbers read from JSON
JSON_KEYS = frozenset({"encoding", "version", "network", "templates"})
NETWORK_KEYS = frozenset({"nodes", "connections"})
NODE_KEYS = frozenset({"key", "bias", "response", "activation", "aggregation"})
CONNECTION_KEYS = frozenset({"key", "weight", "enabled", "innovation"})


@dataclass(frozen=True, slots=True, kw_only=True)
class CppnNode:
    """A neat node gene: output ``act(bias + response * sum(w x))``."""

    key: int
    bias: float
    response: float
    activation: str
    aggregation: str = AGGREGATION

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "key": self.key,
            "bias": self.bias,
            "response": self.response,
            "activation": self.activation,
            "aggregation": self.aggregation,
        }


@dataclass(frozen=True, slots=True)
class CppnConnection:
    """A neat connection gene from node ``key[0]`` to node ``key[1]``."""

    key: tuple[int, int]
    weight: float
    enabled: bool
    innovation: int

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "key": list(self.key),
            "weight": self.weight,
            "enabled": self.enabled,
            "innovation": self.innovation,
        }


@dataclass(frozen=True, slots=True)
class CppnGenome:
    """A CPPN genome: neat's node and connection genes (in neat's order) and the 8 templates.

    Args:
        nodes: output and hidden node genes.
        connections: connection genes.
        templates: the 8 template modules (0-3 rectangles, 4-7 discs).
    """

    nodes: tuple[CppnNode, ...]
    connections: tuple[CppnConnection, ...]
    templates: tuple[Template, ...]


def _n_outputs(compat: Compat) -> int:
    """The network's output count: 6, or the original's 10 (compat ``network_outputs``)."""
    return N_ORIGINAL_CPPN_OUTPUTS if compat.network_outputs else N_OUTPUTS


def _neat_params(rates: MutationRates, n_outputs: int = N_OUTPUTS) -> dict[str, str]:
    """The genome section of a neat config as a parameter dict (neat parses strings)."""
    m, c, s = (str(float(x)) for x in (rates.morphology, rates.controller, rates.sigma))
    params = {
        "num_inputs": str(N_INPUTS),
        "num_outputs": str(n_outputs),
        "num_hidden": str(N_HIDDEN),
        "feed_forward": "True",
        "initial_connection": INITIAL_CONNECTION,
        "compatibility_disjoint_coefficient": "1.0",
        "compatibility_weight_coefficient": "1.0",
        # every structural operator fires independently with its own probability, and a failed
        # one does nothing (neat's "surer" mode would turn it into another change)
        "single_structural_mutation": "False",
        "structural_mutation_surer": "false",
        "conn_add_prob": m,
        "conn_delete_prob": m,
        "node_add_prob": m,
        "node_delete_prob": m,
        "activation_default": DEFAULT_ACTIVATION,
        "activation_options": " ".join(ACTIVATIONS),
        "activation_mutate_rate": c,
        "aggregation_default": AGGREGATION,
        "aggregation_options": AGGREGATION,
        "aggregation_mutate_rate": "0.0",
        "enabled_default": "True",
        "enabled_mutate_rate": "0.0",
    }
    for name, init, bounds, replace, mutate in (
        ("bias", BIAS_INIT, BIAS_RANGE, m, c),
        ("response", RESPONSE_INIT, RESPONSE_RANGE, m, c),
        ("weight", WEIGHT_INIT, WEIGHT_RANGE, c, c),
    ):
        params.update(
            {
                f"{name}_init_mean": str(init[0]),
                f"{name}_init_stdev": str(init[1]),
                f"{name}_init_type": "gaussian",
                f"{name}_min_value": str(bounds[0]),
                f"{name}_max_value": str(bounds[1]),
                f"{name}_replace_rate": replace,
                f"{name}_mutate_rate": mutate,
                f"{name}_mutate_power": s,
            }
        )
    return params


def _network_config(n_outputs: int = N_OUTPUTS) -> DefaultGenomeConfig:
    """A genome configuration to evaluate networks with (its rates do not matter)."""
    return DefaultGenome.parse_config(_neat_params(MutationRates(0.0, 0.0, 0.0), n_outputs))


@contextmanager
def _stdlib_random_from(rng: np.random.Generator) -> Iterator[None]:
    """Seed Python's global ``random`` (neat-python's source) from ``rng``; restore it afterwards."""
    state = random.getstate()
    random.seed(int(rng.integers(2**63)))
    try:
        yield
    finally:
        random.setstate(state)


def _to_neat(genome: CppnGenome) -> DefaultGenome:
    """A fresh, mutable neat genome with the same genes, in the same order."""
    out = DefaultGenome(GENOME_KEY)
    for node in genome.nodes:
        gene = DefaultNodeGene(node.key)
        gene.bias = node.bias
        gene.response = node.response
        gene.activation = node.activation
        gene.aggregation = node.aggregation
        gene.time_constant = 1.0  # neat's fixed default (init N(1, 0), never mutated)
        out.nodes[node.key] = gene
    for conn in genome.connections:
        cgene = DefaultConnectionGene(conn.key, innovation=conn.innovation)
        cgene.weight = conn.weight
        cgene.enabled = conn.enabled
        out.connections[conn.key] = cgene
    return out


def _from_neat(neat_genome: DefaultGenome, templates: tuple[Template, ...]) -> CppnGenome:
    nodes = tuple(
        CppnNode(
            key=g.key, bias=float(g.bias), response=float(g.response), activation=g.activation,
            aggregation=g.aggregation,
        )
        for g in neat_genome.nodes.values()
    )
    connections = tuple(
        CppnConnection((int(g.key[0]), int(g.key[1])), float(g.weight), bool(g.enabled), int(g.innovation))
        for g in neat_genome.connections.values()
    )
    return CppnGenome(nodes, connections, templates)


@lru_cache(maxsize=4096)
def _evaluation_order(
    connections: tuple[tuple[int, int], ...], input_keys: tuple[int, ...], output_keys: tuple[int, ...]
) -> tuple[tuple[int, tuple[int, ...]], ...]:
    """neat's ``FeedForwardNetwork.create`` for the enabled ``connections`` (in the genome's order):
    the nodes it evaluates, in its order, each with its input links as indices into
    ``connections``. It depends on the topology alone, which most children share with their parent
    (weights, biases and responses mutate far more often), so it is kept per topology; the values
    are the genome's (``tests/encodings/test_cppn.py`` compares the result with neat's ``create``)."""
    layers, required = feed_forward_layers(list(input_keys), list(output_keys), list(connections))
    feeding = required | set(input_keys)
    # create's loops: every layer's nodes in its order, every node's links in the genome's
    return tuple(
        (node, tuple(i for i, (src, dst) in enumerate(connections) if dst == node and src in feeding))
        for layer in layers
        for node in layer
    )


class _Network:
    """The genome's feed-forward network, evaluated like neat's ``FeedForwardNetwork`` on arrays.

    neat decides which nodes are needed and in which order; this evaluates the same node list
    (``act(bias + response * sum(w x))``, links in neat's order) on every row of an input array.

    Args:
        genome: the genome.
        config: a genome configuration with the genome's number of outputs.
        neat_092: compat ``cppn_evaluation``: drop the nodes neat-python 0.92 would not compute
            (those without an enabled input connection, and those fed by a dropped node).
    """

    def __init__(self, genome: CppnGenome, config: DefaultGenomeConfig, *, neat_092: bool = False) -> None:
        connections = [conn for conn in genome.connections if conn.enabled]
        keys = tuple(conn.key for conn in connections)
        nodes = {node.key: node for node in genome.nodes}
        self.output_keys = tuple(config.output_keys)
        self.evals = [
            (
                node, nodes[node].activation, nodes[node].bias, nodes[node].response,
                tuple((keys[i][0], connections[i].weight) for i in links),
            )
            for node, links in _evaluation_order(keys, tuple(config.input_keys), self.output_keys)
        ]
        if neat_092:  # neat's node list is in topological order, so one pass finds them
            computed = set(INPUT_KEYS)
            kept = []
            for entry in self.evals:
                links = entry[4]
                if links and all(source in computed for source, _ in links):
                    computed.add(entry[0])
                    kept.append(entry)
            self.evals = kept

    def __call__(self, inputs: NDArray[np.float64]) -> NDArray[np.float64]:
        values = {key: inputs[:, i] for i, key in enumerate(INPUT_KEYS)}
        zero = np.zeros(len(inputs))
        with np.errstate(all="ignore"):
            for node, name, bias, response, links in self.evals:
                total = zero
                for source, weight in links:
                    total = total + values[source] * weight
                values[node] = activate(name, bias + response * total)
        # neat leaves an output it cannot compute at 0.0
        return np.stack([values.get(key, zero) for key in self.output_keys], axis=1)


def network_outputs(genome: CppnGenome, inputs: Any, *, compat: Compat = Compat()) -> NDArray[np.float64]:
    """Raw outputs of the genome's generator network for arbitrary inputs.

    Args:
        genome: the CPPN genome.
        inputs: array of shape (n, 3), one query per row (for example x, y and a constant to draw
            the paper's Figure 3).
        compat: the switches the genome was made under (``network_outputs``: 10 outputs;
            ``cppn_evaluation``: neat 0.92's evaluation).

    Returns:
        Array of shape (n, 6), or (n, 10) with ``network_outputs``: the network's outputs, before
        any clipping.

    Raises:
        Rem2dError: ``inputs`` does not have shape (n, 3).
    """
    network = _Network(genome, _network_config(_n_outputs(compat)), neat_092=compat.cppn_evaluation)
    return network(check_inputs(inputs))


class CppnEncoding:
    """The CPPN encoding: a neat-python network queried site by site (see the module docstring).

    Args:
        limits: depth (levels, root = 1) and module limits; development stops at them.
        compat: the original's behaviours to restore (:mod:`rem2d_mj.encodings.compat`; default none).
        closed_loop: give the templates feedback gains and evolve them (default off: open loop);
            a node takes its gains from the template it is made of.
    """

    name = "cppn"

    def __init__(
        self, limits: Limits = DEFAULT_LIMITS, *, closed_loop: bool = False, compat: Compat = Compat()
    ) -> None:
        self.limits = limits
        self.closed_loop = closed_loop
        self.compat = compat
        self._templates = TemplateSource.for_encoding(compat, feedback=closed_loop, network=True)
        self._n_outputs = _n_outputs(compat)
        self._configs: dict[tuple[float, float, float], DefaultGenomeConfig] = {}
        # development only reads a configuration, so it gets one that mutation never touches
        self._network_config = _network_config(self._n_outputs)

    def _config(self, rates: MutationRates) -> DefaultGenomeConfig:
        """The neat genome configuration for ``rates`` (cached), reset for a new call."""
        key = (float(rates.morphology), float(rates.controller), float(rates.sigma))
        config = self._configs.get(key)
        if config is None:
            if len(self._configs) >= MAX_CACHED_CONFIGS:
                self._configs.clear()
            config = DefaultGenome.parse_config(_neat_params(rates, self._n_outputs))
            self._configs[key] = config
        # neat keeps its node-key counter on the config: restart it from each genome's own keys
        config.node_indexer = None
        return config

    def random_genome(self, rng: np.random.Generator) -> CppnGenome:
        """A new neat genome (``configure_new``) and 8 random templates.

        Args:
            rng: the only source of randomness.
        """
        config = self._config(MutationRates(0.0, 0.0, 0.0))  # rates do not matter for new genomes
        config.innovation_tracker = InnovationTracker()
        neat_genome = DefaultGenome(GENOME_KEY)
        with _stdlib_random_from(rng):
            neat_genome.configure_new(config)
        return _from_neat(neat_genome, self._templates.new(rng))

    def mutate(self, genome: CppnGenome, rates: MutationRates, rng: np.random.Generator) -> CppnGenome:
        """A mutated copy of ``genome``: neat's own mutation at the mapped rates, then the templates.

        Args:
            genome: left untouched.
            rates: M drives the network topology, bias and response replacement and the template
                shapes; C the weights, biases, responses, activations and template controllers.
            rng: the only source of randomness.
        """
        config = self._config(rates)
        # innovation numbers continue from the genome's own, so new genes never reuse a live one
        config.innovation_tracker = InnovationTracker(
            max((c.innovation for c in genome.connections), default=0)
        )
        neat_genome = _to_neat(genome)
        with _stdlib_random_from(rng):
            neat_genome.mutate(config)
        templates = mutate_templates(
            genome.templates, rates, rng, feedback=self.closed_loop, doubling=self.compat.doubling_mutation
        )
        return _from_neat(neat_genome, templates)

    def develop(self, genome: CppnGenome) -> Blueprint:
        """The blueprint the genome's network grows (deterministic; within ``limits``)."""
        return develop_tree(
            _Network(genome, self._network_config, neat_092=self.compat.cppn_evaluation),
            genome.templates,
            self.limits,
            compat=self.compat,
        )

    def to_json(self, genome: CppnGenome) -> dict[str, Any]:
        """JSON form: ``encoding``, ``version``, the ``network`` genes and the ``templates``."""
        return {
            "encoding": self.name,
            "version": CPPN_VERSION,
            "network": {
                "nodes": [n.to_dict() for n in genome.nodes],
                "connections": [c.to_dict() for c in genome.connections],
            },
            "templates": templates_to_json(genome.templates),
        }

    def from_json(self, data: Any) -> CppnGenome:
        """Parse the form written by :meth:`to_json`.

        Raises:
            GenomeError: a field is missing or malformed, or the network is not a valid
                feed-forward neat genome; the message names the field.
        """
        data = check_genome_head(self.name, data, CPPN_VERSION, JSON_KEYS)
        network = expect_mapping("cppn.network", data.get("network"), NETWORK_KEYS)
        nodes = _nodes_from_json(network.get("nodes"), self._n_outputs)
        keys = {n.key for n in nodes}
        connections = _connections_from_json(network.get("connections"), keys, self._n_outputs)
        return CppnGenome(nodes, connections, templates_from_json("cppn.templates", data.get("templates")))

    def describe(self, genome: CppnGenome) -> str:
        """For example ``cppn: 10 hidden nodes, 52/54 connections enabled; 7 modules, depth 3``."""
        hidden = sum(node.key >= self._n_outputs for node in genome.nodes)
        enabled = sum(c.enabled for c in genome.connections)
        blueprint = self.develop(genome)
        return (
            f"cppn: {hidden} hidden nodes, {enabled}/{len(genome.connections)} connections enabled; "
            f"{len(blueprint)} modules, depth {blueprint.depth}"
        )


def _nodes_from_json(raw: Any, n_outputs: int = N_OUTPUTS) -> tuple[CppnNode, ...]:
    items = expect_list("cppn.network.nodes", raw)
    nodes = []
    seen: set[int] = set()
    for i, item in enumerate(items):
        where = f"cppn.network.nodes[{i}]"
        fields = expect_mapping(where, item, NODE_KEYS)
        key = parse_int(where, fields, "key", 0, MAX_KEY)
        if key in seen:
            raise GenomeError(f"node {key} appears twice", at=(where, "key"))
        seen.add(key)
        nodes.append(
            CppnNode(
                key=key,
                bias=parse_number(where, fields, "bias", BIAS_RANGE),
                response=parse_number(where, fields, "response", RESPONSE_RANGE),
                activation=parse_choice(where, fields, "activation", ACTIVATIONS),
                aggregation=parse_choice(where, fields, "aggregation", (AGGREGATION,)),
            )
        )
    missing = [k for k in range(n_outputs) if k not in seen]
    if missing:
        raise GenomeError(
            f"cppn.network.nodes: output node {missing[0]} is missing; outputs are 0-{n_outputs - 1}"
        )
    return tuple(nodes)


def _connections_from_json(
    raw: Any, node_keys: set[int], n_outputs: int = N_OUTPUTS
) -> tuple[CppnConnection, ...]:
    items = expect_list("cppn.network.connections", raw)
    sources = (node_keys - set(range(n_outputs))) | set(INPUT_KEYS)
    connections: list[CppnConnection] = []
    keys: list[tuple[int, int]] = []
    for i, item in enumerate(items):
        where = f"cppn.network.connections[{i}]"
        fields = expect_mapping(where, item, CONNECTION_KEYS)
        pair = fields.get("key")
        if (
            not isinstance(pair, list)
            or len(pair) != 2
            or any(isinstance(k, bool) or not isinstance(k, int) for k in pair)
        ):
            raise GenomeError(f"expected [source, target] node keys, got {pair!r}", at=(where, "key"))
        key = (pair[0], pair[1])
        if key[0] not in sources:
            raise GenomeError(
                f"{where}.key: source {key[0]} is not an input (-1..-{N_INPUTS}) or hidden node"
            )
        if key[1] not in node_keys:
            raise GenomeError(f"target {key[1]} is not a hidden or output node", at=(where, "key"))
        if key in keys:
            raise GenomeError(f"connection {list(key)} appears twice", at=(where, "key"))
        if creates_cycle(keys, key):
            raise GenomeError(
                f"{where}.key: connection {list(key)} closes a cycle; the network must be feed-forward"
            )
        keys.append(key)
        connections.append(
            CppnConnection(
                key=key,
                weight=parse_number(where, fields, "weight", WEIGHT_RANGE),
                enabled=parse_bool(where, fields, "enabled"),
                innovation=parse_int(where, fields, "innovation", 0, MAX_KEY),
            )
        )
    return tuple(connections)
