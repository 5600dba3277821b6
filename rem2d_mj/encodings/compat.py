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

Deviations that no switch restores, and why: the 0.2-m-wide rectangles themselves (outside the
module's range, so not a valid blueprint; they are clamped, as the original clamps them on their
first mutation), the CPPN and CE ``setMorph`` shape outputs (G2: a different network output layout),
the L-System's truncation order (L7) and up to 21
modules (L6; set ``[limits] max_modules = 21`` for that), the CE network fixes (CE1-CE10, CE12-CE15).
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
        raise ConfigError(f"compat: expected a profile name or a list of switch names, got {value!r}")
    choices = (*PROFILES, *COMPAT_SWITCHES)
    for name in names:
        if name not in COMPAT_SWITCHES:
            raise ConfigError(
                f"compat: unknown profile or switch {name!r}{suggest(name, choices)}; choose from {', '.join(choices)}"
            )
    return Compat(**{name: True for name in names})
