"""Cellular encoding: rewrite rules grow the generator network (paper, "Cellular Encoding").

After Gruau et al. (1994), as the original code simplified it. A :class:`CellularGenome` holds 10
rewrite rules (*schemes*) and the 8 template modules. A scheme has one or two *products*; each
product names the scheme its cell follows next (its *symbol*, 0-9) and carries a weight and one of
the 15 activation functions of the CPPN. A two-product scheme also has a division type.

Development starts from one cell (symbol 0) between an input node and an output node, and
rewrites every cell 10 times (each pass rewrites the cells that existed when it began, in the order
they were made), stopping as soon as there are 50 cells. A cell is rewritten by the scheme its
symbol names:

* one product (*change type*): the cell takes the product's symbol and activation, and all its
  outgoing links take the product's weight;
* two products, *sequential* division: a new cell (product 1) takes over all of the cell's
  outgoing links, which take product 1's weight; the cell (product 0) keeps its inputs and gets a
  single link to the new cell with product 0's weight;
* two products, *parallel* division: a new cell (product 1) gets a copy of every incoming link
  (same weight) and of every outgoing link (product 1's weight); the cell's own outgoing links take
  product 0's weight.

The network is a directed acyclic graph (both divisions keep it one). To query it, the links that
leave the input node carry the raw inputs: the ``k``-th of them (in the order links were made)
carries site sign, depth and parent template in turn (``k mod 3``), and while there are fewer than
3 such links the last one also carries the inputs that have no link of their own, so every input
always reaches the network. A cell's activity ``a`` integrates its net input over propagation
passes (no leak, no clamp); a link from a cell carries ``act(a * w)``, the cell's activation of its
activity times the link's weight (as in the original). The values arriving at the output node,
link by link (in the order links were made) and pass after pass, are dealt round robin to the 6
outputs: with ``k`` links into the output node, ``max(6, k)`` values are dealt, so each output gets
exactly one value when ``k <= 6`` (the passes after the first give the echoes of a small network)
and every link counts once when ``k > 6``. The outputs are then read as in every
generator network (see :mod:`rem2d_mj.encodings._network`).

Mutation, per scheme: with the morphological rate M its product list is replaced by 1-2 new random
products, otherwise with rate M one product's symbol changes; with rate M the division type flips;
each product's weight is perturbed by ``N(0, sigma)`` (clipped to ``[-1, 1]``) and its activation
changes, each with the controller rate C. Then every template is mutated.

Compatibility switches (:mod:`rem2d_mj.encodings.compat`):

* ``ce_network`` (CE1-CE8, CE13, CE14) develops and queries the network as the original did. An
  input cell and an output cell (both with scheme 0's first activation) and one working cell
  (symbol 0, layer 1). Each of the 10 passes rewrites the working cells that existed when it
  began, in list order, until more than 50 exist: one product changes the symbol and sets the
  outgoing weights, not the activation; a sequential division appends a new cell (layer + 1) and
  moves to it only every other outgoing link (the 1st, 3rd, ...: the original edited the list it
  iterated), leaving the targets' records of their inputs as they were; a parallel division
  appends a sibling at the same layer and gives every cell recorded as an input of the old one a
  new link to it with the weight of that cell's *first* link. Query: activities 0; the input
  cell's ``k``-th link of ``n`` carries input
  ``int(3 k / n)`` (depth, template, site), and the one scalar ``sum_k act_in(x_k)`` is added to
  every cell it links to, once; then full sweeps over the cells by layer (list order within a
  layer), each cell clamping its activity to ``[-1, 1]`` and sending ``sum_l act(a w_l)``, the same
  value, along every link (adding it to the target's activity, or appending it to the outputs),
  until enough values exist; the first 6 (9 with ``network_outputs``) are the outputs.
* ``ce_mutation`` (CE9, CE10, CE15): with rate M a scheme's products are replaced by 1-2 new
  ones with weights ``U(0, 1)`` and the old activations at their positions (a position the old
  list lacked gets a random one; the original kept spare activations hidden, so a scheme that
  drops to one product and later gets two back draws its second afresh here); then each weight
  is perturbed with rate C. Activations, symbols and division types never mutate otherwise. A
  new genome's schemes get one such mutation at rates 0.5 (the original's construction).
"""

from __future__ import annotations

import enum
import heapq
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rem2d_mj.blueprint import DEFAULT_LIMITS, Blueprint, Limits
from rem2d_mj.encodings._activations import ACTIVATIONS, activate
from rem2d_mj.encodings._json import (
    check_genome_head,
    expect_list,
    expect_mapping,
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
    n_outputs,
)
from rem2d_mj.encodings.compat import Compat
from rem2d_mj.encodings.templates import (
    MutationRates,
    Template,
    TemplateSource,
    mutate_templates,
)
from rem2d_mj.errors import GenomeError

__all__ = [
    "CE_VERSION",
    "CellularEncoding",
    "CellularGenome",
    "Division",
    "Product",
    "Scheme",
    "network_outputs",
]

CE_VERSION = 1
N_SCHEMES = 10  # rewrite rules; a product's symbol names one of them
MAX_PRODUCTS = 2
N_ITERATIONS = 10  # rewriting passes over the cells
MAX_CELLS = 50  # development stops as soon as the network has this many cells
ORIGINAL_WEIGHTS = (0.0, 1.0)  # compat ce_mutation: the original's replacement weights
CONSTRUCTION_RATES = MutationRates(0.5, 0.5, 0.5)  # compat ce_mutation: the original's first mutation
WEIGHT_RANGE = (-1.0, 1.0)  # product weights: new ones uniform, mutated ones clipped
INPUT_ORDER = (2, 0, 1)  # the input node's links carry site sign, depth, parent template, in turn
JSON_KEYS = frozenset({"encoding", "version", "schemes", "templates"})
SCHEME_KEYS = frozenset({"division", "products"})
PRODUCT_KEYS = frozenset({"symbol", "weight", "activation"})
_INPUT = -1  # source index of the input node
_OUTPUT = -2  # target index of the output node


class Division(enum.StrEnum):
    """How a two-product scheme divides a cell."""

    SEQUENTIAL = "sequential"
    PARALLEL = "parallel"


@dataclass(frozen=True, slots=True)
class Product:
    """One product of a scheme: the next symbol, the weight and the activation it gives."""

    symbol: int
    weight: float
    activation: str

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"symbol": self.symbol, "weight": self.weight, "activation": self.activation}


@dataclass(frozen=True, slots=True)
class Scheme:
    """A rewrite rule: 1-2 products; ``division`` applies when there are two."""

    products: tuple[Product, ...]
    division: Division

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"division": self.division.value, "products": [p.to_dict() for p in self.products]}


@dataclass(frozen=True, slots=True)
class CellularGenome:
    """A cellular-encoding genome: the 10 schemes and the 8 template modules.

    Args:
        schemes: scheme ``i`` rewrites the cells whose symbol is ``i``; cell 0 starts with symbol 0.
        templates: the 8 template modules (0-3 rectangles, 4-7 discs).
    """

    schemes: tuple[Scheme, ...]
    templates: tuple[Template, ...]


class _Link:
    """A weighted link while the network develops; endpoints are cell indices or the terminals."""

    __slots__ = ("source", "target", "weight")

    def __init__(self, source: int, target: int, weight: float) -> None:
        self.source = source
        self.target = target
        self.weight = weight


class _Cell:
    """A cell while the network develops: its symbol, activation and ordered links."""

    __slots__ = ("symbol", "activation", "inputs", "outputs")

    def __init__(self, symbol: int, activation: str, inputs: list[_Link], outputs: list[_Link]) -> None:
        self.symbol = symbol
        self.activation = activation
        self.inputs = inputs
        self.outputs = outputs


class _Growth:
    """The network under development: cells plus the input node's and output node's link lists."""

    def __init__(self, schemes: tuple[Scheme, ...]) -> None:
        self.schemes = schemes
        first_in = _Link(_INPUT, 0, 1.0)  # links from the input node carry the raw input: no weight
        first_out = _Link(0, _OUTPUT, 1.0)
        self.cells = [_Cell(0, schemes[0].products[0].activation, [first_in], [first_out])]
        self.input_links = [first_in]
        self.output_links = [first_out]

    def run(self) -> _Growth:
        for _ in range(N_ITERATIONS):
            for index in range(len(self.cells)):  # only the cells that existed when the pass began
                self._rewrite(index)
                if len(self.cells) >= MAX_CELLS:
                    return self
        return self

    def _add_input(self, link: _Link) -> None:
        (self.input_links if link.source == _INPUT else self.cells[link.source].outputs).append(link)

    def _add_output(self, link: _Link) -> None:
        (self.output_links if link.target == _OUTPUT else self.cells[link.target].inputs).append(link)

    def _rewrite(self, index: int) -> None:
        cell = self.cells[index]
        scheme = self.schemes[cell.symbol]
        first = scheme.products[0]
        if len(scheme.products) == 1:
            cell.symbol, cell.activation = first.symbol, first.activation
            for link in cell.outputs:
                link.weight = first.weight
            return
        second = scheme.products[1]
        new_index = len(self.cells)
        new = _Cell(second.symbol, second.activation, [], [])
        self.cells.append(new)
        if scheme.division is Division.SEQUENTIAL:
            # the links keep their place in their targets' input lists
            for link in cell.outputs:
                link.source, link.weight = new_index, second.weight
            new.outputs = cell.outputs
            bridge = _Link(index, new_index, first.weight)
            cell.outputs = [bridge]
            new.inputs = [bridge]
        else:
            for link in list(cell.inputs):
                copy = _Link(link.source, new_index, link.weight)
                self._add_input(copy)
                new.inputs.append(copy)
            for link in list(cell.outputs):
                link.weight = first.weight
                copy = _Link(new_index, link.target, second.weight)
                self._add_output(copy)
                new.outputs.append(copy)
        cell.symbol, cell.activation = first.symbol, first.activation


class _CellNetwork:
    """A developed network, compiled for evaluation on arrays (cells in topological order).

    Args:
        genome: the genome.
        n_out: how many outputs the values are dealt to (6, or 9 with ``network_outputs``).
    """

    def __init__(self, genome: CellularGenome, n_out: int = N_OUTPUTS) -> None:
        growth = _Growth(genome.schemes).run()
        cells = growth.cells
        order = _topological_order(cells)
        position = {index: i for i, index in enumerate(order)}
        channels = _input_channels(len(growth.input_links))
        carried = {id(link): channels[k] for k, link in enumerate(growth.input_links)}
        self.n_cells = len(cells)
        self.activations = tuple(cells[c].activation for c in order)
        # per cell: the input channels it reads and its (source position, weight) cell links
        self.inputs = tuple(
            tuple(ch for link in cells[c].inputs if link.source == _INPUT for ch in carried[id(link)])
            for c in order
        )
        self.links = tuple(
            tuple((position[link.source], link.weight) for link in cells[c].inputs if link.source != _INPUT)
            for c in order
        )
        self.outputs = tuple((position[link.source], link.weight) for link in growth.output_links)
        self.n_out = n_out
        self.n_passes = math.ceil(n_out / min(len(self.outputs), n_out))

    def __call__(self, inputs: NDArray[np.float64]) -> NDArray[np.float64]:
        x = inputs.T
        shape = (self.n_passes, len(inputs))
        activity: list[NDArray[np.float64]] = []
        # what a link carries depends only on its source and weight, and a cell's outgoing links
        # share one weight: each signal is computed once (a third of the links' count); the key
        # tells 0.0 from -0.0, which compare equal
        signals: dict[tuple[int, float, float], NDArray[np.float64]] = {}

        def signal(source: int, weight: float) -> NDArray[np.float64]:
            key = (source, weight, math.copysign(1.0, weight))
            carried = signals.get(key)
            if carried is None:
                carried = signals[key] = self._signal(activity, source, weight)
            return carried

        with np.errstate(all="ignore"):
            for channels, links in zip(self.inputs, self.links, strict=True):
                net = np.zeros(shape)  # summed in place: the same additions in the same order
                for ch in channels:
                    net += x[ch]
                for source, weight in links:
                    net += signal(source, weight)
                # the activity integrates the net input over the passes (no leak, no clamp)
                activity.append(np.cumsum(net, axis=0) if self.n_passes > 1 else net)
            arriving = [
                signal(source, weight)[p]
                for p in range(self.n_passes)
                for source, weight in self.outputs
            ]
            out = np.zeros((len(inputs), self.n_out))
            for i, value in enumerate(arriving[: max(self.n_out, len(self.outputs))]):
                out[:, i % self.n_out] += value  # inf + -inf gives NaN, which the decoding reads as 0
        return out

    def _signal(self, activity: list[NDArray[np.float64]], source: int, weight: float) -> NDArray[np.float64]:
        """What a link carries: its source cell's activation of activity times link weight."""
        return activate(self.activations[source], activity[source] * weight)


class _OLink:
    """A link of the original's network: its target cell (``None``: the output cell) and weight."""

    __slots__ = ("target", "weight")

    def __init__(self, target: _OCell | None, weight: float) -> None:
        self.target = target
        self.weight = weight


class _OCell:
    """A cell of the original's network: symbol, activation, layer, outgoing links and the cells
    recorded as its inputs (which, as in the original, a sequential division does not update)."""

    __slots__ = ("activation", "inputs", "layer", "links", "symbol")

    def __init__(
        self,
        symbol: int,
        activation: str,
        layer: int,
        links: list[_OLink],
        inputs: list[_OCell] | None = None,
    ) -> None:
        self.symbol = symbol
        self.activation = activation
        self.layer = layer
        self.links = links
        self.inputs: list[_OCell] = inputs if inputs is not None else []


class _OriginalCellNetwork:
    """The original's network, developed and queried as it did (compat ``ce_network``).

    See the module docstring. Only the working cells count towards the cell limit and are
    rewritten; the input cell sends its scalar once per query, before the sweeps. A cell records
    its inputs when a link to it is made, and a sequential division leaves those records as they
    were, so a later parallel division of a target also links the cell that fed it before.

    Args:
        genome: the genome.
        n_out: how many values a query collects (6, or 9 with ``network_outputs``).
    """

    def __init__(self, genome: CellularGenome, n_out: int = N_OUTPUTS) -> None:
        schemes = genome.schemes
        self.input_activation = schemes[0].products[0].activation
        source = _OCell(-1, self.input_activation, 0, [])  # the input cell
        first = _OCell(0, self.input_activation, 1, [_OLink(None, 1.0)], [source])
        source.links.append(_OLink(first, 1.0))
        self.input_links = source.links
        cells = [first]
        for _ in range(N_ITERATIONS):
            for cell in list(cells):  # the cells that existed when the pass began
                self._rewrite(cell, cells, schemes)
                if len(cells) > MAX_CELLS:
                    break
            if len(cells) > MAX_CELLS:
                break
        self.n_cells = len(cells)
        self.n_out = n_out
        order = sorted(range(len(cells)), key=lambda i: cells[i].layer)  # stable: list order in a layer
        index = {id(cells[i]): k for k, i in enumerate(order)}
        # per cell, in sweep order: activation, link weights, targets (sweep index; -1 the output)
        self.cells = tuple(
            (
                cells[i].activation,
                np.array([link.weight for link in cells[i].links]),
                tuple(-1 if link.target is None else index[id(link.target)] for link in cells[i].links),
            )
            for i in order
        )
        self.fed = tuple(index[id(link.target)] for link in self.input_links if link.target is not None)
        per_sweep = sum(targets.count(-1) for _, _, targets in self.cells)
        self.n_sweeps = math.ceil(n_out / per_sweep) if per_sweep else 0

    def _rewrite(self, cell: _OCell, cells: list[_OCell], schemes: tuple[Scheme, ...]) -> None:
        scheme = schemes[cell.symbol]
        first = scheme.products[0]
        if len(scheme.products) == 1:  # the activation stays (CE8)
            cell.symbol = first.symbol
            for link in cell.links:
                link.weight = first.weight
            return
        second = scheme.products[1]
        if scheme.division is Division.SEQUENTIAL:
            # only every other link moves (CE6); the old cell keeps the rest and gains the bridge;
            # the moved links' targets still record the old cell as their input
            moved, kept = cell.links[0::2], cell.links[1::2]
            new = _OCell(second.symbol, second.activation, cell.layer + 1, moved, [cell])
            for link in moved:
                link.weight = second.weight
            cell.links = [*kept, _OLink(new, first.weight)]
        else:
            new = _OCell(second.symbol, second.activation, cell.layer, [], list(cell.inputs))
            for link in cell.links:
                new.links.append(_OLink(link.target, second.weight))
                if link.target is not None:
                    link.target.inputs.append(new)
                link.weight = first.weight
            # every recorded input gets a link to the new cell, weighted like its first link (CE7)
            for source in cell.inputs:
                source.links.append(_OLink(new, source.links[0].weight))
        cell.symbol, cell.activation = first.symbol, first.activation
        cells.append(new)

    def __call__(self, inputs: NDArray[np.float64]) -> NDArray[np.float64]:
        n_links = len(self.input_links)
        activity = [np.zeros(len(inputs)) for _ in self.cells]
        values: list[NDArray[np.float64]] = []
        with np.errstate(all="ignore"):
            # the input links' weights are the inputs, in contiguous blocks; one scalar for all
            scalar = sum(
                activate(self.input_activation, inputs[:, int(k / n_links * N_INPUTS)])
                for k in range(n_links)
            )
            for target in self.fed:
                activity[target] = activity[target] + scalar
            for _ in range(self.n_sweeps):
                for k, (name, weights, targets) in enumerate(self.cells):
                    a = np.clip(activity[k], -1.0, 1.0)
                    activity[k] = a
                    if not targets:
                        continue
                    out = activate(name, a[:, None] * weights[None, :]).sum(axis=1)
                    for target in targets:
                        if target < 0:
                            values.append(out)
                        else:
                            activity[target] = activity[target] + out
        out = np.zeros((len(inputs), self.n_out))
        for i, value in enumerate(values[: self.n_out]):
            out[:, i] = value
        return out


def _input_channels(n_links: int) -> list[tuple[int, ...]]:
    """The inputs each of the input node's ``n_links`` links carries (see the module docstring)."""
    if n_links >= N_INPUTS:
        return [(INPUT_ORDER[k % N_INPUTS],) for k in range(n_links)]
    return [(INPUT_ORDER[k],) for k in range(n_links - 1)] + [INPUT_ORDER[n_links - 1 :]]


def _topological_order(cells: list[_Cell]) -> list[int]:
    """Cell indices, every cell after the cells that feed it (ties broken by index)."""
    pending = [sum(link.source != _INPUT for link in cell.inputs) for cell in cells]
    ready = [i for i, n in enumerate(pending) if n == 0]
    heapq.heapify(ready)
    order = []
    while ready:
        i = heapq.heappop(ready)
        order.append(i)
        for link in cells[i].outputs:
            if link.target != _OUTPUT:
                pending[link.target] -= 1
                if pending[link.target] == 0:
                    heapq.heappush(ready, link.target)
    return order


def _network(genome: CellularGenome, compat: Compat) -> _CellNetwork | _OriginalCellNetwork:
    """The genome's developed network, as the switches ``ce_network`` and ``network_outputs`` say."""
    kind = _OriginalCellNetwork if compat.ce_network else _CellNetwork
    return kind(genome, n_outputs(compat))


def network_outputs(genome: CellularGenome, inputs: Any, *, compat: Compat = Compat()) -> NDArray[np.float64]:
    """Raw outputs of the genome's generator network for arbitrary inputs.

    Args:
        genome: the cellular-encoding genome.
        inputs: array of shape (n, 3), one query per row (for example x, y and a constant to draw
            the paper's Figure 3).
        compat: the switches to develop and query it under (``ce_network``, ``network_outputs``).

    Returns:
        Array of shape (n, 6), or (n, 9) with ``network_outputs``: the network's outputs, before
        any clipping.

    Raises:
        Rem2dError: ``inputs`` does not have shape (n, 3).
    """
    return _network(genome, compat)(check_inputs(inputs))


def _random_product(rng: np.random.Generator) -> Product:
    return Product(
        symbol=int(rng.integers(N_SCHEMES)),
        weight=float(rng.uniform(*WEIGHT_RANGE)),
        activation=ACTIVATIONS[int(rng.integers(len(ACTIVATIONS)))],
    )


def _random_products(rng: np.random.Generator) -> tuple[Product, ...]:
    return tuple(_random_product(rng) for _ in range(int(rng.integers(1, MAX_PRODUCTS + 1))))


def _other(rng: np.random.Generator, current: int, n: int) -> int:
    """A uniformly drawn integer in ``[0, n)`` other than ``current``."""
    value = int(rng.integers(n - 1))
    return value + 1 if value >= current else value


def _mutate_product(
    product: Product, rates: MutationRates, rng: np.random.Generator, doubling: bool = False
) -> Product:
    weight, activation = product.weight, product.activation
    if rng.random() < rates.controller:
        # compat ``doubling_mutation``: the original's w + N(w, sigma)
        noise = rng.normal(0.0, rates.sigma) + (weight if doubling else 0.0)
        weight = float(np.clip(weight + noise, *WEIGHT_RANGE))
    if rng.random() < rates.controller:
        activation = ACTIVATIONS[_other(rng, ACTIVATIONS.index(activation), len(ACTIVATIONS))]
    return Product(product.symbol, weight, activation)


def _mutate_scheme_original(
    scheme: Scheme, rates: MutationRates, rng: np.random.Generator, doubling: bool = False
) -> Scheme:
    """The original's scheme mutation (compat ``ce_mutation``, CE9 and CE10; see the module docstring)."""
    products = scheme.products
    if rng.random() < rates.morphology:
        replaced = []
        for i in range(int(rng.integers(1, MAX_PRODUCTS + 1))):
            symbol = int(rng.integers(N_SCHEMES))
            weight = float(rng.uniform(*ORIGINAL_WEIGHTS))
            if i < len(products):
                activation = products[i].activation
            else:
                activation = ACTIVATIONS[int(rng.integers(len(ACTIVATIONS)))]
            replaced.append(Product(symbol, weight, activation))
        products = tuple(replaced)
    weights = []
    for product in products:
        weight = product.weight
        if rng.random() < rates.controller:
            noise = rng.normal(0.0, rates.sigma) + (weight if doubling else 0.0)
            weight = float(np.clip(weight + noise, *WEIGHT_RANGE))
        weights.append(replace(product, weight=weight))
    return Scheme(tuple(weights), scheme.division)


def _mutate_scheme(
    scheme: Scheme, rates: MutationRates, rng: np.random.Generator, doubling: bool = False
) -> Scheme:
    if rng.random() < rates.morphology:
        products = _random_products(rng)
    else:
        mutable = list(scheme.products)
        if rng.random() < rates.morphology:
            i = int(rng.integers(len(mutable)))
            mutable[i] = replace(mutable[i], symbol=_other(rng, mutable[i].symbol, N_SCHEMES))
        products = tuple(_mutate_product(p, rates, rng, doubling) for p in mutable)
    division = scheme.division
    if rng.random() < rates.morphology:
        division = Division.PARALLEL if division is Division.SEQUENTIAL else Division.SEQUENTIAL
    return Scheme(products, division)


class CellularEncoding:
    """The cellular encoding: rewrite rules grow a network that is queried site by site.

    See the module docstring for development, query and mutation.

    Args:
        limits: depth (levels, root = 1) and module limits; development stops at them.
        compat: the original's behaviours to restore (:mod:`rem2d_mj.encodings.compat`; default none).
        closed_loop: give the templates feedback gains and evolve them (default off: open loop);
            a node takes its gains from the template it is made of.
    """

    name = "ce"

    def __init__(
        self, limits: Limits = DEFAULT_LIMITS, *, closed_loop: bool = False, compat: Compat = Compat()
    ) -> None:
        self.limits = limits
        self.closed_loop = closed_loop
        self.compat = compat
        self._templates = TemplateSource.for_encoding(compat, feedback=closed_loop, network=True)

    def random_genome(self, rng: np.random.Generator) -> CellularGenome:
        """10 random schemes and 8 random templates.

        Each scheme has 1 or 2 products (equally likely) with uniform symbols, weights in
        ``[-1, 1]`` and activations, and a uniform division type.

        Args:
            rng: the only source of randomness.
        """
        schemes = tuple(
            Scheme(_random_products(rng), (Division.SEQUENTIAL, Division.PARALLEL)[int(rng.integers(2))])
            for _ in range(N_SCHEMES)
        )
        if self.compat.ce_mutation:  # the original mutated every new genome once (CE15)
            doubling = self.compat.doubling_mutation
            schemes = tuple(_mutate_scheme_original(s, CONSTRUCTION_RATES, rng, doubling) for s in schemes)
        return CellularGenome(schemes, self._templates.new(rng))

    def mutate(
        self, genome: CellularGenome, rates: MutationRates, rng: np.random.Generator
    ) -> CellularGenome:
        """A mutated copy of ``genome`` (schemes, then templates; see the module docstring).

        Args:
            genome: left untouched.
            rates: M drives product lists, symbols, division types and template shapes; C the
                weights, activations and template controllers; sigma the weight perturbation.
            rng: the only source of randomness.
        """
        operator = _mutate_scheme_original if self.compat.ce_mutation else _mutate_scheme
        schemes = tuple(operator(s, rates, rng, self.compat.doubling_mutation) for s in genome.schemes)
        templates = mutate_templates(
            genome.templates, rates, rng, feedback=self.closed_loop, doubling=self.compat.doubling_mutation
        )
        return CellularGenome(schemes, templates)

    def develop(self, genome: CellularGenome) -> Blueprint:
        """The blueprint the genome's network grows (deterministic; within ``limits``)."""
        return develop_tree(_network(genome, self.compat), genome.templates, self.limits, compat=self.compat)

    def to_json(self, genome: CellularGenome) -> dict[str, Any]:
        """JSON form: ``encoding``, ``version``, the ``schemes`` and the ``templates``."""
        return {
            "encoding": self.name,
            "version": CE_VERSION,
            "schemes": [s.to_dict() for s in genome.schemes],
            "templates": templates_to_json(genome.templates),
        }

    def from_json(self, data: Any) -> CellularGenome:
        """Parse the form written by :meth:`to_json`.

        Raises:
            GenomeError: a field is missing or malformed; the message names the field.
        """
        data = check_genome_head(self.name, data, CE_VERSION, JSON_KEYS)
        items = expect_list("ce.schemes", data.get("schemes"), N_SCHEMES, items="schemes")
        schemes = tuple(_scheme_from_json(f"ce.schemes[{i}]", item) for i, item in enumerate(items))
        return CellularGenome(schemes, templates_from_json("ce.templates", data.get("templates")))

    def describe(self, genome: CellularGenome) -> str:
        """For example ``ce: 4 parallel, 3 sequential, 3 one-product schemes; 50 cells; 6 modules, depth 3``.

        Counts the scheme kinds, then develops the genome (network cells, blueprint size and depth).
        """
        kinds = [s.division.value if len(s.products) == 2 else "one-product" for s in genome.schemes]
        network = _network(genome, self.compat)
        blueprint = develop_tree(network, genome.templates, self.limits, compat=self.compat)
        counts = ", ".join(f"{kinds.count(k)} {k}" for k in ("parallel", "sequential", "one-product"))
        size = f"{len(blueprint)} modules, depth {blueprint.depth}"
        return f"ce: {counts} schemes; {network.n_cells} cells; {size}"


def _scheme_from_json(where: str, raw: Any) -> Scheme:
    fields = expect_mapping(where, raw, SCHEME_KEYS)
    division = Division(parse_choice(where, fields, "division", [d.value for d in Division]))
    items = expect_list(f"{where}.products", fields.get("products"))
    if not 1 <= len(items) <= MAX_PRODUCTS:
        raise GenomeError(f"expected 1 to {MAX_PRODUCTS} products, got {len(items)}", at=(where, "products"))
    products = []
    for i, item in enumerate(items):
        here = f"{where}.products[{i}]"
        product = expect_mapping(here, item, PRODUCT_KEYS)
        products.append(
            Product(
                symbol=parse_int(here, product, "symbol", 0, N_SCHEMES - 1),
                weight=parse_number(here, product, "weight", WEIGHT_RANGE),
                activation=parse_choice(here, product, "activation", ACTIVATIONS),
            )
        )
    return Scheme(tuple(products), division)
