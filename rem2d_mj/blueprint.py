"""Blueprints: the directed trees of modules that every encoding develops into.

A :class:`Blueprint` is an immutable tuple of :class:`Node` s in pre-order (every parent before
its children). Node ``i`` holds its module (shape parameters), the site of its parent it hangs
from, the sine controller of the joint that attaches it, and the template index it came from (for
colouring; optional). The root has no parent, no site, and its controller is unused.

Depth is counted in levels: a lone root has depth 1, so the paper's "depth of the directed tree
limited to 8 nodes" is ``max_depth = 8`` (deepest node index 7 below the root). No limits, whether
set in a file, a run configuration or code, may exceed the project's hard caps
``MAX_DEPTH_CAP = 32`` levels and ``MAX_MODULES_CAP = 64`` modules: the paper uses 8 and 20, the
original's trees reach 21-41 nodes, and a 5,000-module chain took minutes and gigabytes to
simulate (MuJoCo itself gives up past 1,023 bodies in a chain).

JSON form (``format`` and ``version`` are required)::

    {"format": "rem2d-mj/blueprint", "version": 1,
     "nodes": [{"parent": null, "site": null, "template": 0,
                "module": {"type": "rectangle", "width": 0.8, "height": 0.6, "angle": 1.57},
                "controller": {"amplitude": 0.5, "phase": 0.0, "frequency": 2.0, "offset": 0.1}},
               {"parent": 0, "site": "left", ...}]}

A closed-loop controller adds its non-zero feedback gains (``angle_gain``, ``contact_gain``,
``orientation_gain``) to the controller object; a missing gain is 0, so open-loop files are unchanged.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Collection, Iterator, Mapping, Sequence
from dataclasses import KW_ONLY, dataclass, field
from typing import Any

from rem2d_mj.atomic import write_json_atomic
from rem2d_mj.controller import FEEDBACK_GAINS, SineController
from rem2d_mj.errors import BlueprintError, Key, Rem2dError, check_header, suggest
from rem2d_mj.inputs import parse_json, read_text
from rem2d_mj.modules import SITES, Disc, Module, ModuleType, Rectangle, Site

__all__ = [
    "BLUEPRINT_FORMAT",
    "BLUEPRINT_VERSION",
    "Blueprint",
    "DEFAULT_LIMITS",
    "Limits",
    "MAX_DEPTH_CAP",
    "MAX_MODULES_CAP",
    "Node",
    "check_parts",
    "controller_from_json",
    "load_blueprint",
    "module_from_json",
    "nodes_from_json",
    "preorder",
    "reject_unknown",
    "save_blueprint",
]

BLUEPRINT_FORMAT = "rem2d-mj/blueprint"
BLUEPRINT_VERSION = 1
N_TEMPLATES = 8
MAX_DEPTH_CAP = 32  # levels: the hard cap on any limits (the paper uses 8)
MAX_MODULES_CAP = 64  # modules: the hard cap on any limits (the paper uses 20)
_CAPS = {"max_depth": MAX_DEPTH_CAP, "max_modules": MAX_MODULES_CAP}
DOCUMENT_KEYS = frozenset({"format", "version", "limits", "nodes"})
NODE_KEYS = frozenset({"parent", "site", "template", "module", "controller"})
CONTROLLER_KEYS = ("amplitude", "phase", "frequency", "offset")
Where = tuple[Key, ...]  # a location in a document (rem2d_mj.errors)


@dataclass(frozen=True, slots=True)
class Limits:
    """Size limits of a creature: tree depth in levels (root = 1) and number of modules.

    Raises:
        BlueprintError: a limit is not an int in [1, its hard cap] (``MAX_DEPTH_CAP``,
            ``MAX_MODULES_CAP``).
    """

    max_depth: int = 8
    max_modules: int = 20

    def __post_init__(self) -> None:
        for name, cap in _CAPS.items():
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise BlueprintError(f"expected an int >= 1, got {value!r}", at=("limits", name))
            if value > cap:
                problem = f"{value} is above the hard cap of {cap}; use at most {cap}"
                raise BlueprintError(problem, at=("limits", name))


DEFAULT_LIMITS = Limits()


@dataclass(frozen=True, slots=True)
class Node:
    """One module of a blueprint and the joint that attaches it to its parent."""

    module: Module
    controller: SineController = field(default_factory=SineController)
    _: KW_ONLY  # where it hangs, by name: Node(module, controller, parent=0, site=Site.TOP)
    parent: int | None = None
    site: Site | None = None
    template: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {
            "parent": self.parent,
            "site": None if self.site is None else self.site.value,
            "template": self.template,
            "module": self.module.to_dict(),
            "controller": self.controller.to_dict(),
        }


@dataclass(frozen=True)
class Blueprint:
    """An immutable, validated directed tree of modules in pre-order.

    Args:
        nodes: the nodes, root first, every parent before its children.
        limits: depth and size limits the tree must respect.

    Raises:
        BlueprintError: the tree is malformed, a parameter is out of range or a limit is broken.
    """

    nodes: tuple[Node, ...]
    limits: Limits = DEFAULT_LIMITS
    _children: tuple[tuple[int, ...], ...] = field(init=False, repr=False, compare=False)
    _depths: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        nodes = tuple(self.nodes)
        object.__setattr__(self, "nodes", nodes)
        if not nodes:
            raise BlueprintError("a blueprint needs at least the root node", at=("blueprint", "nodes"))
        children: list[list[int]] = [[] for _ in nodes]
        depths: list[int] = []
        used: set[tuple[int, Site]] = set()
        for i, node in enumerate(nodes):
            at = ("blueprint", "nodes", i)
            check_parts(at, node.module, node.controller, error=BlueprintError)
            if node.template is not None and not (
                type(node.template) is int and 0 <= node.template < N_TEMPLATES
            ):
                raise BlueprintError(
                    f"expected null or an int in [0, {N_TEMPLATES - 1}], got {node.template!r}",
                    at=(*at, "template"),
                )
            if i == 0:
                if node.parent is not None or node.site is not None:
                    raise BlueprintError("the root must have parent null and site null", at=at)
                depths.append(1)
                continue
            if not isinstance(node.parent, int) or isinstance(node.parent, bool) or not 0 <= node.parent < i:
                raise BlueprintError(
                    f"expected the index of an earlier node (0..{i - 1}), got {node.parent!r}",
                    at=(*at, "parent"),
                )
            if not isinstance(node.site, Site):
                raise BlueprintError(f"expected one of left, right, top, got {node.site!r}", at=(*at, "site"))
            if (node.parent, node.site) in used:
                raise BlueprintError(
                    f"site {node.site.value!r} of node {node.parent} is already taken", at=(*at, "site")
                )
            used.add((node.parent, node.site))
            children[node.parent].append(i)
            depths.append(depths[node.parent] + 1)
        where_nodes = ("blueprint", "nodes")
        if len(nodes) > self.limits.max_modules:
            raise BlueprintError(
                f"{len(nodes)} modules exceed the limit of {self.limits.max_modules}", at=where_nodes
            )
        if max(depths) > self.limits.max_depth:
            problem = f"depth {max(depths)} exceeds the limit of {self.limits.max_depth} levels"
            raise BlueprintError(problem, at=where_nodes)
        if not _is_preorder(children):
            raise BlueprintError("nodes must be listed in pre-order (depth first)", at=where_nodes)
        object.__setattr__(self, "_children", tuple(tuple(c) for c in children))
        object.__setattr__(self, "_depths", tuple(depths))

    def __len__(self) -> int:
        return len(self.nodes)

    def __iter__(self) -> Iterator[Node]:
        return iter(self.nodes)

    def __getitem__(self, index: int) -> Node:
        return self.nodes[index]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Blueprint):
            return NotImplemented
        return self.nodes == other.nodes

    def __hash__(self) -> int:
        return hash(self.nodes)

    @property
    def depth(self) -> int:
        """Depth of the tree in levels (a lone root has depth 1)."""
        return max(self._depths)

    def children(self, index: int) -> tuple[int, ...]:
        """Indices of node ``index``'s children in list order."""
        return self._children[index]

    def node_depth(self, index: int) -> int:
        """Level of node ``index`` (root = 1)."""
        return self._depths[index]

    def free_sites(self, index: int) -> tuple[Site, ...]:
        """Sites of node ``index`` that have no child, in the original's order (left, right, top)."""
        taken = {self.nodes[c].site for c in self._children[index]}
        return tuple(s for s in SITES if s not in taken)

    def leaves(self) -> tuple[int, ...]:
        """Indices of the nodes without children."""
        return tuple(i for i, c in enumerate(self._children) if not c)

    def subtree(self, index: int) -> tuple[int, ...]:
        """Indices of node ``index`` and all its descendants (pre-order)."""
        out = [index]
        for c in self._children[index]:
            out.extend(self.subtree(c))
        return tuple(out)

    def to_dict(self) -> dict[str, Any]:
        """JSON form (see the module docstring)."""
        return {
            "format": BLUEPRINT_FORMAT,
            "version": BLUEPRINT_VERSION,
            "limits": {"max_depth": self.limits.max_depth, "max_modules": self.limits.max_modules},
            "nodes": [n.to_dict() for n in self.nodes],
        }

    def to_json(self) -> str:
        """JSON text; floats are written with full precision, so the round trip is exact."""
        return json.dumps(self.to_dict(), indent=1)

    @classmethod
    def from_dict(cls, data: Any, *, limits: Limits | None = None) -> Blueprint:
        """Parse the JSON form; ``limits`` overrides the file's own limits."""
        check_header("blueprint", data, fmt=BLUEPRINT_FORMAT, version=BLUEPRINT_VERSION, error=BlueprintError)
        reject_unknown(("blueprint",), data, DOCUMENT_KEYS, error=BlueprintError)
        if limits is None:
            raw = data.get("limits", {})
            if not isinstance(raw, Mapping):
                raise BlueprintError("expected an object", at=("blueprint", "limits"))
            reject_unknown(("blueprint", "limits"), raw, {"max_depth", "max_modules"}, error=BlueprintError)
            limits = Limits(**{k: raw[k] for k in raw}) if raw else DEFAULT_LIMITS
        nodes = nodes_from_json(("blueprint", "nodes"), data.get("nodes"), limits, error=BlueprintError)
        return cls(nodes, limits)

    @classmethod
    def from_json(cls, text: str, *, limits: Limits | None = None) -> Blueprint:
        """Parse JSON text."""
        return cls.from_dict(parse_json(text, "blueprint", error=BlueprintError), limits=limits)


def preorder(children: Sequence[Sequence[int]]) -> list[int]:
    """Node indices of a tree (``children[i]`` = node ``i``'s children, root 0) in pre-order.

    Encodings grow trees in other orders; this gives the depth-first order blueprints require.
    """
    order: list[int] = []
    stack = [0]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(children[i]))
    return order


def _is_preorder(children: list[list[int]]) -> bool:
    return preorder(children) == list(range(len(children)))


def reject_unknown(
    at: Where, data: Mapping[str, Any], allowed: Collection[str], *, error: type[Rem2dError]
) -> None:
    """Raise ``error`` at ``at`` for the first key of ``data`` not in ``allowed`` (with a suggestion)."""
    for key in data:
        if key not in allowed:
            raise error(f"unknown key {key!r}{suggest(str(key), allowed)}", at=at)


def _number(at: Where, data: Mapping[str, Any], key: str, error: type[Rem2dError]) -> float:
    if key not in data:
        raise error("missing", at=(*at, key))
    value = data[key]
    try:
        number = float(value) if not isinstance(value, bool) and isinstance(value, (int, float)) else math.nan
    except OverflowError:  # an integer too large for a float
        number = math.inf
    if not math.isfinite(number):
        raise error(f"expected a finite number, got {_short(value)}", at=(*at, key))
    return number


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def nodes_from_json(at: Where, raw: Any, limits: Limits, *, error: type[Rem2dError]) -> tuple[Node, ...]:
    """Parse the JSON list of nodes at ``at`` (its size checked against ``limits`` first).

    The tree itself is checked by :class:`Blueprint`; every problem found here is an ``error`` at
    the field's location.
    """
    if not isinstance(raw, Sequence) or isinstance(raw, (str, bytes)):
        raise error("expected a list of nodes", at=at)
    if len(raw) > limits.max_modules:  # before parsing them: a file may list thousands
        raise error(f"{len(raw)} modules exceed the limit of {limits.max_modules}", at=at)
    return tuple(_node_from_json((*at, i), item, error) for i, item in enumerate(raw))


def _node_from_json(at: Where, data: Any, error: type[Rem2dError]) -> Node:
    if not isinstance(data, Mapping):
        raise error("expected an object", at=at)
    reject_unknown(at, data, NODE_KEYS, error=error)
    module = module_from_json((*at, "module"), data.get("module"), error=error)
    controller = controller_from_json((*at, "controller"), data.get("controller", {}), error=error)
    site_value = data.get("site")
    site: Site | None
    if site_value is None:
        site = None
    else:
        try:
            site = Site(site_value)
        except ValueError:
            hint = suggest(str(site_value), [s.value for s in Site])
            problem = f"expected 'left', 'right' or 'top', got {site_value!r}{hint}"
            raise error(problem, at=(*at, "site")) from None
    parent = data.get("parent")
    if parent is not None and (isinstance(parent, bool) or not isinstance(parent, int)):
        raise error(f"expected null or a node index, got {parent!r}", at=(*at, "parent"))
    template = data.get("template")
    return Node(module=module, controller=controller, parent=parent, site=site, template=template)


def module_from_json(at: Where, data: Any, *, error: type[Rem2dError]) -> Module:
    """Parse a module's JSON object at ``at`` (its ranges are checked by :func:`check_parts`)."""
    if not isinstance(data, Mapping):
        raise error("expected an object", at=at)
    kind = data.get("type")
    if kind == ModuleType.RECTANGLE:
        reject_unknown(at, data, {"type", "width", "height", "angle"}, error=error)
        return Rectangle(*(_number(at, data, k, error) for k in ("width", "height", "angle")))
    if kind == ModuleType.DISC:
        reject_unknown(at, data, {"type", "radius", "angle"}, error=error)
        return Disc(*(_number(at, data, k, error) for k in ("radius", "angle")))
    hint = suggest(str(kind), ["rectangle", "disc"])
    raise error(f"expected 'rectangle' or 'disc', got {kind!r}{hint}", at=(*at, "type"))


def controller_from_json(at: Where, data: Any, *, error: type[Rem2dError]) -> SineController:
    """Parse a controller's JSON object at ``at``; a missing feedback gain is 0."""
    if not isinstance(data, Mapping):
        raise error("expected an object", at=at)
    reject_unknown(at, data, {*CONTROLLER_KEYS, *FEEDBACK_GAINS}, error=error)
    gains = {k: _number(at, data, k, error) for k in FEEDBACK_GAINS if k in data}
    return SineController(*(_number(at, data, k, error) for k in CONTROLLER_KEYS), **gains)


def check_parts(at: Where, module: Module, controller: SineController, *, error: type[Rem2dError]) -> None:
    """Raise ``error`` for the first parameter of ``module`` or ``controller`` outside its range.

    ``at`` is where the two sit (a node, a template): the error is at ``at + (part, parameter)``.
    """
    if not isinstance(module, (Rectangle, Disc)):
        raise error(f"expected a Rectangle or Disc, got {module!r}", at=(*at, "module"))
    for part, problems in (("module", module.validate()), ("controller", controller.validate())):
        if problems:
            name, problem = problems[0]
            raise error(problem, at=(*at, part, name))


def save_blueprint(blueprint: Blueprint, path: str | os.PathLike[str]) -> None:
    """Write ``blueprint`` as versioned JSON, atomically."""
    write_json_atomic(path, blueprint.to_dict())


def load_blueprint(path: str | os.PathLike[str], *, limits: Limits | None = None) -> Blueprint:
    """Read a blueprint JSON file; every problem is a :class:`BlueprintError` naming the field.

    The file must be a regular UTF-8 file of at most ``MAX_INPUT_BYTES`` (:mod:`rem2d_mj.inputs`).
    """
    return Blueprint.from_json(read_text(path, error=BlueprintError), limits=limits)
