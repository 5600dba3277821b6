"""Growing a blueprint by querying a generator network (paper, "Neuroevolution").

Shared by the CPPN and the cellular encoding: both develop a *generator network* that maps 3
inputs to 6 outputs, and this module turns such a network and the genome's 8 template modules into
a :class:`~rem2d_mj.blueprint.Blueprint`.

The tree grows breadth first, one level per iteration. The root is template 0's module and
controller (template index 0). In each iteration every node created in the previous iteration is
queried once per site, in the order left, right, top, with the inputs

1. the parent's depth index ``d`` (root 0) mapped linearly from ``[0, max_depth - 1]`` to
   ``[1, -1]``: ``1 - 2 d / (max_depth - 1)``;
2. the parent's template index ``t`` mapped to ``[-1, 1]``: ``-1 + 2 t / 7``;
3. the site's sign: left -1, top 0, right +1.

The 6 outputs ``o0 … o5`` (NaN read as 0) decide:

* ``o0 > 0.5``: a child is attached at that site;
* ``o1`` clipped to ``[-1, 1]``: its template ``floor((o1 + 1) / 2 * 8)``, clamped to 0…7; the
  child's module is that template's module;
* ``o2 … o5`` clipped to ``[-1, 1]``: the joint's amplitude ``(o2 + 1) / 2``, phase ``o3`` rad,
  frequency ``5 o4`` rad/s and offset ``pi o5`` rad, clamped to half the child's side-site angle;
  the joint's closed-loop feedback gains (beyond the paper; zero unless evolved) are its template's.

Growth stops at ``max_modules`` nodes (in creation order) and never goes below ``max_depth``
levels. The inputs only take ``(max_depth - 1) x 8 x 3`` distinct values, so the network is
evaluated once, on all of them, per development; the growth itself is then table look-ups.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from rem2d_mj.blueprint import Blueprint, Limits, Node, preorder
from rem2d_mj.controller import SineController
from rem2d_mj.encodings.templates import N_TEMPLATES, Template, max_offset
from rem2d_mj.errors import Rem2dError
from rem2d_mj.modules import SITES, Disc, Module, Site

__all__ = [
    "EXPRESS_THRESHOLD",
    "N_INPUTS",
    "N_OUTPUTS",
    "NetworkFunction",
    "check_inputs",
    "develop_tree",
    "query_grid",
]

N_INPUTS = 3  # depth, parent template, site sign
N_OUTPUTS = 6  # express, template, amplitude, phase, frequency, offset
EXPRESS_THRESHOLD = 0.5  # o0 above this attaches a child (the original's value)
FREQUENCY_SCALE = 5.0  # rad/s per unit output (the original's 0.1 rad per 0.02 s step)

NetworkFunction = Callable[[NDArray[np.float64]], NDArray[np.float64]]
"""A generator network: inputs of shape (n, 3) to raw outputs of shape (n, 6)."""


def query_grid(max_depth: int) -> NDArray[np.float64]:
    """Every input a development can query, shape ``(max_depth - 1, 8, 3, 3)``.

    Entry ``[d, t, s]`` holds the inputs for a parent at depth index ``d`` (root 0) made from
    template ``t``, queried at site ``SITES[s]``.

    Args:
        max_depth: the depth limit in levels (root = 1); parents at the last level are never queried.
    """
    levels = max(max_depth - 1, 0)
    depth = 1.0 - 2.0 * np.arange(levels, dtype=np.float64) / max(max_depth - 1, 1)
    template = -1.0 + 2.0 * np.arange(N_TEMPLATES, dtype=np.float64) / (N_TEMPLATES - 1)
    sign = np.array([site.sign for site in SITES], dtype=np.float64)
    grid = np.empty((levels, N_TEMPLATES, len(SITES), N_INPUTS), dtype=np.float64)
    grid[..., 0] = depth[:, None, None]
    grid[..., 1] = template[None, :, None]
    grid[..., 2] = sign[None, None, :]
    return grid


def check_inputs(inputs: Any) -> NDArray[np.float64]:
    """``inputs`` as a float array of shape (n, 3).

    Raises:
        Rem2dError: the array does not have shape (n, 3).
    """
    array = np.asarray(inputs, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != N_INPUTS:
        raise Rem2dError(f"inputs: expected an array of shape (n, {N_INPUTS}), got shape {array.shape}")
    return array


class _Choices:
    """The growth decisions of every grid entry, as Python lists indexed ``[d][t][s]``."""

    def __init__(self, outputs: NDArray[np.float64], templates: tuple[Template, ...]) -> None:
        out = np.where(np.isnan(outputs), 0.0, outputs)
        self.express = (out[..., 0] > EXPRESS_THRESHOLD).tolist()
        clipped = np.clip(out[..., 1:], -1.0, 1.0)
        index = np.floor((clipped[..., 0] + 1.0) / 2.0 * N_TEMPLATES)
        template = np.clip(index, 0, N_TEMPLATES - 1).astype(np.int64)
        bounds = np.array([min(max_offset(t.module), math.pi) for t in templates])[template]
        self.template = template.tolist()
        self.amplitude = ((clipped[..., 1] + 1.0) / 2.0).tolist()
        self.phase = clipped[..., 2].tolist()
        self.frequency = (FREQUENCY_SCALE * clipped[..., 3]).tolist()
        self.offset = np.clip(math.pi * clipped[..., 4], -bounds, bounds).tolist()

    def controller(self, d: int, t: int, s: int) -> SineController:
        return SineController(
            amplitude=self.amplitude[d][t][s],
            phase=self.phase[d][t][s],
            frequency=self.frequency[d][t][s],
            offset=self.offset[d][t][s],
        )


def develop_tree(
    network: NetworkFunction, templates: tuple[Template, ...], limits: Limits, *, disc_leaves: bool = False
) -> Blueprint:
    """Grow the blueprint a generator network encodes (see the module docstring).

    Args:
        network: the generator network, inputs (n, 3) to outputs (n, 6).
        templates: the genome's 8 template modules; template 0 is the root.
        limits: depth and size limits; growth stops at them.
        disc_leaves: discs grow no children (compat switch ``disc_leaves``, the original's growth).
    """
    root = _Grown(templates[0].module, templates[0].controller, None, None, 0)
    levels = limits.max_depth - 1
    if levels < 1 or limits.max_modules < 2:
        return _preorder([root], [[]], limits)
    grid = query_grid(limits.max_depth)
    outputs = np.asarray(network(grid.reshape(-1, N_INPUTS)), dtype=np.float64)
    choices = _Choices(outputs.reshape(grid.shape[:-1] + (N_OUTPUTS,)), templates)
    grown = [root]
    children: list[list[int]] = [[]]
    frontier = [0]
    for depth in range(levels):
        next_frontier = []
        for parent in frontier:
            t = grown[parent].template
            if disc_leaves and isinstance(grown[parent].module, Disc):
                continue
            for s, site in enumerate(SITES):
                if len(grown) >= limits.max_modules:
                    return _preorder(grown, children, limits)
                if not choices.express[depth][t][s]:
                    continue
                child_t = choices.template[depth][t][s]
                template = templates[child_t]
                controller = choices.controller(depth, t, s)
                if template.controller.has_feedback:  # closed loop: the gains are the template's
                    controller = controller.with_gains(template.controller.gains)
                grown.append(_Grown(template.module, controller, parent, site, child_t))
                children.append([])
                children[parent].append(len(grown) - 1)
                next_frontier.append(len(grown) - 1)
        frontier = next_frontier
    return _preorder(grown, children, limits)


class _Grown(NamedTuple):
    """A node as grown, breadth first; ``parent`` is a breadth-first index."""

    module: Module
    controller: SineController
    parent: int | None
    site: Site | None
    template: int


def _preorder(grown: list[_Grown], children: list[list[int]], limits: Limits) -> Blueprint:
    """Renumber breadth-first nodes depth first (children in site order), as blueprints require."""
    order = preorder(children)
    new_index = {old: new for new, old in enumerate(order)}
    nodes = []
    for old in order:
        g = grown[old]
        parent = None if g.parent is None else new_index[g.parent]
        nodes.append(Node(g.module, g.controller, parent, g.site, g.template))
    return Blueprint(tuple(nodes), limits)


# --- JSON helpers shared by the network encodings -------------------------------------------------
