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

Two compatibility switches (:mod:`rem2d_mj.encodings.compat`) restore the original's growth:

* ``network_outputs`` (G2-G6): the network has the original's 9 read outputs. ``o0 > 0.5``
  expresses; ``o1`` clipped to ``[-1, 1]`` gives the template ``int((o1 / 2 + 0.5) * 7)`` (template 7
  only at saturation); the child's module is the template's, then the original's ``setMorph(o2,
  o3, o4)`` on the raw outputs: a rectangle becomes a square of side ``0.25 o2 + 0.25`` and a
  disc gets radius ``o2 + 1.5`` (both clamped to their ranges, so 0.5 unless ``o2 > 1``;
  ``o3`` is ignored), the side-site angle ``(o4 + 1) / 2 * pi`` (rectangle) or ``pi / 4 + (o4 + 1) / 2
  * 7 pi / 4`` (disc), clamped; the joint's amplitude ``(o5 + 1) / 2``, phase ``o6``, offset
  ``pi o7`` clamped to half the *template's* side-site angle, frequency ``5 o8`` rad/s.
* ``network_growth`` (G1, G7, G10): the root is queried with the template input 1.0 (the
  original's module reference -1) and a template ``t`` with ``1 - 2 (t + 1) / 8``; growth goes on
  until the tree has more than ``max_modules`` nodes (the original's ``max_size``, checked before
  each parent is expanded, so a parent may still add all its children; the original's runs in
  ``docs/replication.md`` set it to 20, its shipped config to 40) and the tree is then cut to
  ``max_modules`` nodes in depth-first order (the original cut at 21 with its ``MAX_MODULES = 20``;
  here at the limit).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from rem2d_mj.blueprint import Blueprint, Limits, Node, preorder
from rem2d_mj.controller import SineController
from rem2d_mj.encodings.compat import Compat
from rem2d_mj.encodings.templates import N_TEMPLATES, Template, max_offset
from rem2d_mj.errors import Rem2dError
from rem2d_mj.modules import (
    DISC_ANGLE_RANGE,
    DISC_RADIUS_RANGE,
    RECT_ANGLE_RANGE,
    RECT_SIZE_RANGE,
    SITES,
    Disc,
    Module,
    Rectangle,
    Site,
)

__all__ = [
    "EXPRESS_THRESHOLD",
    "N_INPUTS",
    "N_ORIGINAL_OUTPUTS",
    "N_OUTPUTS",
    "NetworkFunction",
    "check_inputs",
    "develop_tree",
    "n_outputs",
    "query_grid",
]

N_INPUTS = 3  # depth, parent template, site sign
N_OUTPUTS = 6  # express, template, amplitude, phase, frequency, offset
# compat network_outputs: express, template, 3 setMorph, amplitude, phase, offset, frequency
N_ORIGINAL_OUTPUTS = 9
EXPRESS_THRESHOLD = 0.5  # o0 above this attaches a child (the original's value)
FREQUENCY_SCALE = 5.0  # rad/s per unit output (the original's 0.1 rad per 0.02 s step)

NetworkFunction = Callable[[NDArray[np.float64]], NDArray[np.float64]]
"""A generator network: inputs of shape (n, 3) to raw outputs of shape (n, 6), or (n, 9 or more)
under the compatibility switch ``network_outputs``."""


def n_outputs(compat: Compat) -> int:
    """How many outputs a generator network has to give: 6, or the original's 9 (``network_outputs``)."""
    return N_ORIGINAL_OUTPUTS if compat.network_outputs else N_OUTPUTS


def query_grid(max_depth: int, *, original_inputs: bool = False) -> NDArray[np.float64]:
    """Every input a development can query, shape ``(max_depth - 1, 8, 3, 3)``.

    Entry ``[d, t, s]`` holds the inputs for a parent at depth index ``d`` (root 0) made from
    template ``t``, queried at site ``SITES[s]``.

    Args:
        max_depth: the depth limit in levels (root = 1); parents at the last level are never queried.
        original_inputs: the original's template input ``1 - 2 (t + 1) / 8`` (compat
            ``network_growth``), with a ninth row ``t = 8`` for the root, queried with 1.0.
    """
    levels = max(max_depth - 1, 0)
    depth = 1.0 - 2.0 * np.arange(levels, dtype=np.float64) / max(max_depth - 1, 1)
    if original_inputs:
        template = np.append(1.0 - 2.0 * (np.arange(N_TEMPLATES, dtype=np.float64) + 1.0) / N_TEMPLATES, 1.0)
    else:
        template = -1.0 + 2.0 * np.arange(N_TEMPLATES, dtype=np.float64) / (N_TEMPLATES - 1)
    sign = np.array([site.sign for site in SITES], dtype=np.float64)
    grid = np.empty((levels, len(template), len(SITES), N_INPUTS), dtype=np.float64)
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

    def module(self, d: int, t: int, s: int, template: Template) -> Module:
        """The child's module: an exact copy of its template's."""
        return template.module

    def controller(self, d: int, t: int, s: int) -> SineController:
        return SineController(
            amplitude=self.amplitude[d][t][s],
            phase=self.phase[d][t][s],
            frequency=self.frequency[d][t][s],
            offset=self.offset[d][t][s],
        )


class _OriginalChoices(_Choices):
    """The original's 9-output layout and ``setMorph`` (compat ``network_outputs``, G2-G6)."""

    def __init__(self, outputs: NDArray[np.float64], templates: tuple[Template, ...]) -> None:
        out = np.where(np.isnan(outputs), 0.0, outputs)
        self.express = (out[..., 0] > EXPRESS_THRESHOLD).tolist()
        clipped = np.clip(out[..., :N_ORIGINAL_OUTPUTS], -1.0, 1.0)
        index = np.floor((clipped[..., 1] / 2.0 + 0.5) * (N_TEMPLATES - 1))
        template = np.clip(index, 0, N_TEMPLATES - 1).astype(np.int64)
        # the offset is clamped by the template's angle, before setMorph changes the child's (G6)
        bounds = np.array([min(max_offset(t.module), math.pi) for t in templates])[template]
        self.template = template.tolist()
        self.size = out[..., 2].tolist()  # setMorph reads raw outputs and clamps what it sets
        self.angle = out[..., 4].tolist()
        self.amplitude = ((clipped[..., 5] + 1.0) / 2.0).tolist()
        self.phase = clipped[..., 6].tolist()
        self.offset = np.clip(math.pi * clipped[..., 7], -bounds, bounds).tolist()
        self.frequency = (FREQUENCY_SCALE * clipped[..., 8]).tolist()

    def module(self, d: int, t: int, s: int, template: Template) -> Module:
        """The template's module after the original's ``setMorph(o2, o3, o4)``."""
        return set_morph(template.module, self.size[d][t][s], self.angle[d][t][s])


def _clip(value: float, bounds: tuple[float, float]) -> float:
    """``float(np.clip(value, *bounds))`` for a float, without numpy's per-call cost: NaN stays NaN
    (``max`` and ``min`` keep their first argument when a comparison is false), and the one zero
    bound (a rectangle's angle, 0) meets ``(v3 + 1) / 2 pi``, which is never -0.0, so the two never
    differ in the sign of a zero."""
    return float(min(max(value, bounds[0]), bounds[1]))


def set_morph(module: Module, v1: float, v3: float) -> Module:
    """The original's ``setMorph(v1, v2, v3)`` (v2 is ignored): see the module docstring.

    Args:
        module: the template's module; its kind is kept.
        v1: the size output (raw; infinite values are clamped like any other).
        v3: the side-site angle output (raw).
    """
    if isinstance(module, Rectangle):
        side = _clip(0.25 * v1 + 0.25, RECT_SIZE_RANGE)
        angle = _clip((v3 + 1.0) / 2.0 * math.pi, RECT_ANGLE_RANGE)
        return replace(module, width=side, height=side, angle=angle)
    low = DISC_ANGLE_RANGE[0]
    radius = _clip(v1 + 1.5, DISC_RADIUS_RANGE)
    angle = _clip(low + (v3 + 1.0) / 2.0 * (2.0 * math.pi - low), DISC_ANGLE_RANGE)
    return replace(module, radius=radius, angle=angle)


def develop_tree(
    network: NetworkFunction,
    templates: tuple[Template, ...],
    limits: Limits,
    *,
    compat: Compat = Compat(),
) -> Blueprint:
    """Grow the blueprint a generator network encodes (see the module docstring).

    Args:
        network: the generator network, inputs (n, 3) to outputs (n, 6), or (n, 9) and more with
            ``compat.network_outputs``.
        templates: the genome's 8 template modules; template 0 is the root.
        limits: depth and size limits; growth stops at them.
        compat: the switches read here: ``disc_leaves`` (discs grow no children),
            ``network_outputs`` and ``network_growth`` (the original's growth).
    """
    root = _Grown(templates[0].module, templates[0].controller, None, None, 0)
    levels = limits.max_depth - 1
    if levels < 1 or limits.max_modules < 2:
        return _preorder([root], [[]], limits)
    original = compat.network_growth
    grid = query_grid(limits.max_depth, original_inputs=original)
    raw = np.asarray(network(grid.reshape(-1, N_INPUTS)), dtype=np.float64)
    outputs = raw.reshape(grid.shape[:-1] + (raw.shape[-1],))
    choices = (_OriginalChoices if compat.network_outputs else _Choices)(outputs, templates)
    cap = limits.max_modules
    grown = [root]
    rows = [N_TEMPLATES if original else 0]  # the grid row each node is queried with
    children: list[list[int]] = [[]]
    frontier = [0]
    for depth in range(levels):
        next_frontier = []
        for parent in frontier:
            t = rows[parent]
            if compat.disc_leaves and isinstance(grown[parent].module, Disc):
                continue
            if original and len(grown) > cap:  # the original checks its size before each parent
                return _preorder(grown, children, limits)
            for s, site in enumerate(SITES):
                if len(grown) >= cap and not original:
                    return _preorder(grown, children, limits)
                if not choices.express[depth][t][s]:
                    continue
                child_t = choices.template[depth][t][s]
                template = templates[child_t]
                controller = choices.controller(depth, t, s)
                if template.controller.has_feedback:  # closed loop: the gains are the template's
                    controller = controller.with_gains(template.controller.gains)
                module = choices.module(depth, t, s, template)
                grown.append(_Grown(module, controller, parent, site, child_t))
                rows.append(child_t)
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
    """Renumber breadth-first nodes depth first (children in site order), as blueprints require.

    A tree grown past ``limits.max_modules`` (compat ``network_growth``) keeps its first
    ``max_modules`` nodes in that order, as the original cut its node list.
    """
    order = preorder(children)[: limits.max_modules]
    new_index = {old: new for new, old in enumerate(order)}
    nodes = []
    for old in order:
        g = grown[old]
        parent = None if g.parent is None else new_index[g.parent]
        nodes.append(Node(g.module, g.controller, parent=parent, site=g.site, template=g.template))
    return Blueprint(tuple(nodes), limits)


# --- JSON helpers shared by the network encodings -------------------------------------------------
