"""Encodings: genotype-to-phenotype mappings that all develop into a :class:`~rem2d_mj.Blueprint`.

An encoding is an object with a ``name`` and six operations on its genomes (see
:class:`Encoding`). Genomes are immutable values: ``mutate`` returns a new genome and leaves its
input untouched. All randomness comes from the ``numpy.random.Generator`` passed in.

The four encodings of the paper are registered under short, stable keys: ``direct``,
``lsystem``, ``cppn`` and ``ce``. Two options go beyond the paper (docs/beyond-the-paper.md), both
off by default: ``closed_loop`` (every encoding evolves feedback gains) and ``split_rate`` (the
L-System's rule splitting). ``compat`` (:mod:`rem2d_mj.encodings.compat`) restores the original
code's search behaviours that rem2d-mj fixes, one switch each or all as the ``original`` profile.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from rem2d_mj.blueprint import DEFAULT_LIMITS, Blueprint, Limits
from rem2d_mj.encodings.compat import PROFILES, Compat, parse_compat
from rem2d_mj.encodings.templates import MutationRates, Template
from rem2d_mj.errors import ConfigError, suggest

__all__ = [
    "ENCODING_NAMES",
    "PROFILES",
    "Compat",
    "Encoding",
    "MutationRates",
    "Template",
    "get_encoding",
    "parse_compat",
]


@runtime_checkable
class Encoding(Protocol):
    """What every encoding offers. ``Genome`` is the encoding's own immutable genome type."""

    name: str
    limits: Limits

    def random_genome(self, rng: np.random.Generator) -> Any:
        """A random genome (its 8 template modules included)."""

    def mutate(self, genome: Any, rates: MutationRates, rng: np.random.Generator) -> Any:
        """A mutated copy of ``genome``; rates of 0 return an equal genome."""

    def develop(self, genome: Any) -> Blueprint:
        """The genome's blueprint (deterministic; never breaks ``limits``)."""

    def to_json(self, genome: Any) -> dict[str, Any]:
        """JSON-serialisable form of ``genome`` (with ``encoding`` and ``version`` keys)."""

    def from_json(self, data: dict[str, Any]) -> Any:
        """Parse the form written by :meth:`to_json`; raises :class:`~rem2d_mj.GenomeError`."""

    def describe(self, genome: Any) -> str:
        """A short human-readable summary of ``genome``."""


def _factories() -> dict[str, Callable[..., Encoding]]:
    from rem2d_mj.encodings.cellular import CellularEncoding
    from rem2d_mj.encodings.cppn import CppnEncoding
    from rem2d_mj.encodings.direct import DirectEncoding
    from rem2d_mj.encodings.lsystem import LSystemEncoding

    return {
        "direct": DirectEncoding,
        "lsystem": LSystemEncoding,
        "cppn": CppnEncoding,
        "ce": CellularEncoding,
    }


ENCODING_NAMES: tuple[str, ...] = ("direct", "lsystem", "cppn", "ce")


def get_encoding(
    name: str,
    limits: Limits = DEFAULT_LIMITS,
    *,
    closed_loop: bool = False,
    split_rate: float = 0.0,
    compat: Compat = Compat(),
) -> Encoding:
    """The encoding registered as ``name`` (one of :data:`ENCODING_NAMES`).

    Args:
        name: the encoding's key.
        limits: depth and module limits of development.
        closed_loop: evolve the controllers' feedback gains (every encoding; default: open loop).
        split_rate: the L-System's rule-splitting probability per mutation, in [0, 1]; the other
            encodings have no rules to split and ignore it.
        compat: the original's search behaviours to restore (:mod:`rem2d_mj.encodings.compat`);
            default none (rem2d-mj's fixes).

    Raises:
        ConfigError: an unknown name, or (``lsystem``) a ``split_rate`` outside [0, 1].
    """
    factories = _factories()
    if name not in factories:
        raise ConfigError(
            f"unknown encoding {name!r}{suggest(name, factories)}; choose from {', '.join(ENCODING_NAMES)}"
        )
    if name == "lsystem":
        return factories[name](limits, closed_loop=closed_loop, split_rate=split_rate, compat=compat)
    return factories[name](limits, closed_loop=closed_loop, compat=compat)
