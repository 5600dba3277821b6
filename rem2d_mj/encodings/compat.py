"""Compatibility switches: the original code's behaviour, one switch per deviation that changes search.

rem2d-mj fixes a number of the original gym_rem2D's bugs (the README's "Deliberate differences"
lists every one, by its id). The fixes change how evolution searches, so a replication must be able
to turn them off one at a time to measure what each does. Each field of :class:`Compat` restores one
group of the original's behaviours; :data:`PROFILES` names two sets of them:

* ``"rem2d-mj"`` (the default): every switch off, the documented fixes;
* ``"original"``: every switch on, as close to the original's search as rem2d-mj's blueprints allow.

| switch | ids | the original's behaviour |
|---|---|---|
| ``doubling_mutation`` | D6, L10, CE11 | a controller gene (and a CE product weight) hit by mutation becomes ``x + N(x, sigma)`` = ``2x + N(0, sigma)``, then clipped |
| ``default_templates`` | D1, L1, L2, G13 | templates start at the original's defaults (0.5 x 0.8 rectangles, the original's 0.2 x 0.8 clamped to the range; r 0.25 discs; side-site angle pi/2; random controllers); the L-System's initial population shares one set of them; CPPN and CE genomes mutate their copy once at rates 0.5 |
| ``lsystem_rules`` | L3, L4, L5 | L-System templates are mutated twice per genome mutation, a product is added only to a rule with fewer than 2, and there is no retarget operator |
| ``direct_root_children`` | D2 | a direct genome's root keeps its children: a removal drawn for one of them only skips its subtree in that pass |
| ``direct_iteration`` | D3 | the direct mutation skips the child after a removed one (neither removed nor visited in that pass) and the free site after a used one (free sites in the order left, right, top; the original's list order after earlier removals is not kept) |
| ``disc_leaves`` | M1 | discs never carry children, in every encoding (the original's disc class lacks the connection list its encodings iterate, so a disc has no free site: none of 1,114 disc nodes in 329 of its elites has a child) |
| ``network_outputs`` | G2-G6, P4, CE5 | CPPN and CE networks give the original's 9 read outputs (the CPPN declares 10: 80 of 160 initial connections): express, template ``int((o1 / 2 + 0.5) * 7)`` (7 only at saturation), ``setMorph(o2, o3, o4)`` on a copy of the template (squares of side 0.5 and discs of radius 0.5 unless ``o2 > 1``; the side-site angle from ``o4``), then amplitude, phase, offset (clamped by the *template's* angle), frequency |
| ``network_growth`` | G1, G7, G10 | the root is queried with the template input 1.0 (its module reference -1) and template ``t`` with ``1 - 2 (t + 1) / 8``; growth goes on until the tree has more than ``max_modules`` nodes, checked before each parent (the original's ``max_size``: 20 in its replication runs, 40 in its shipped config), and the tree is then cut to ``max_modules`` in depth-first order |
| ``cppn_evaluation`` | P6 | the CPPN is evaluated as neat-python 0.92 did: a node without an enabled input connection, or fed by such a node, is not computed, and an output that is not computed reads 0.0 (neat 2.0 computes it as ``act(bias)``) |
| ``ce_network`` | CE1-CE4, CE6-CE8, CE13, CE14 | the CE network is developed and queried as the original did: the three inputs collapsed into one scalar, one value per cell sent along all its links, activities clamped to [-1, 1], sweeps by stored layer until enough values arrive, every other link moved in a sequential division, parallel copies weighted by their source's first link, one-product rewrites keep the activation, up to 51 cells |
| ``ce_mutation`` | CE9, CE10, CE15 | a CE scheme's replacement products get weights ``U(0, 1)`` and keep the old activations; activations, product symbols and division types never mutate otherwise; new genomes get one scheme mutation at rates 0.5 |

Deviations that no switch restores, and why:

* the 0.2-m-wide rectangles themselves (outside the module's range, so not a valid blueprint; they
  are clamped, as the original clamps them on their first mutation);
* the L-System's truncation order (L7) and up to 21 modules (L6; set ``[limits] max_modules = 21``
  for that); likewise ``network_growth`` cuts CPPN and CE trees at ``max_modules`` (20), where the
  original kept 21;
* G8 (the site input's sign on discs): a relabelling only, the same input for the same geometric
  site; what differs is the order a disc's sites are queried in, and with ``disc_leaves`` no disc
  is queried at all;
* G9 and G11: the same numbers (depth counted in levels; one vectorised evaluation);
* G12: NaN outputs stay 0 (the original would put NaN into a module or crash on it: bugs never
  become data);
* P1-P3, P7-P9: mechanics with no effect on search; P5 (neat 2.0 gives a split node bias 0, 0.92
  drew it from the initial distribution) is neat's own operator and is kept;
* CE11 is ``doubling_mutation``; CE12 (the unused thresholds) changes nothing but random draws;
* within ``ce_mutation``, the original kept spare activations hidden in its lists, so a scheme that
  lost its second product and later got two back reused an old activation; here it draws a new
  one (the same distribution, without that memory).

``ce_network`` follows the original's development and query step by step where the reference
leaves details open (only working cells are rewritten and counted, new cells are appended, the
input cell sends its scalar once per query, a sequential division leaves its targets' input
records stale, so a later parallel division links the cell that fed them before).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from rem2d_mj.errors import ConfigError, suggest

__all__ = ["COMPAT_SWITCHES", "PROFILES", "Compat", "parse_compat"]


@dataclass(frozen=True, slots=True, kw_only=True)
class Compat:
    """Which of the original's search behaviours to restore (all off: rem2d-mj's fixes)."""

    doubling_mutation: bool = False
    default_templates: bool = False
    lsystem_rules: bool = False
    direct_root_children: bool = False
    direct_iteration: bool = False
    disc_leaves: bool = False
    network_outputs: bool = False
    network_growth: bool = False
    cppn_evaluation: bool = False
    ce_network: bool = False
    ce_mutation: bool = False

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if not isinstance(getattr(self, f.name), bool):
                raise ConfigError(f"compat {f.name}: expected true or false, got {getattr(self, f.name)!r}")

    @property
    def switches(self) -> tuple[str, ...]:
        """The names of the switches that are on."""
        return tuple(f.name for f in dataclasses.fields(self) if getattr(self, f.name))

    @property
    def name(self) -> str:
        """The profile's name if it is one, else the switches joined by commas ("" when none)."""
        for name, profile in PROFILES.items():
            if profile == self and name != "rem2d-mj":
                return name
        return ",".join(self.switches)


COMPAT_SWITCHES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Compat))
PROFILES: dict[str, Compat] = {
    "rem2d-mj": Compat(),
    "original": Compat(**{name: True for name in COMPAT_SWITCHES}),
}


def parse_compat(value: object) -> Compat:
    """A :class:`Compat` from a profile name, switch names joined by commas, or a list of names.

    ``""`` and ``"rem2d-mj"`` are the default (every switch off).

    Raises:
        ConfigError: an unknown profile or switch (with a suggestion), or a value of another type.
    """
    if isinstance(value, str):
        if value in PROFILES:
            return PROFILES[value]
        names = [part.strip() for part in value.split(",") if part.strip()]
    elif isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        names = list(value)
    else:
        raise ConfigError(f"expected a profile name or a list of switch names, got {value!r}", at=("compat",))
    choices = (*PROFILES, *COMPAT_SWITCHES)
    for name in names:
        if name not in COMPAT_SWITCHES:
            hint = suggest(name, choices)
            raise ConfigError(
                f"unknown profile or switch {name!r}{hint}; choose from {', '.join(choices)}", at=("compat",)
            )
    return Compat(**{name: True for name in names})
