"""The 15 activation functions of the generator networks, vectorised (paper, "Cellular Encoding").

The CPPN and the cellular encoding use the same set, with neat-python's definitions (the original
code copied them for its CE): inputs are scaled and clamped exactly as neat-python does, so
``sigmoid`` is ``1 / (1 + exp(-5 z))``, ``tanh`` is ``tanh(2.5 z)``, ``sin`` is ``sin(5 z)`` and
so on. Each function maps a float array elementwise; overflow gives ``inf`` instead of neat's
``OverflowError`` (``square`` and ``cube`` of huge numbers), and callers decide what to do with it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

__all__ = ["ACTIVATIONS", "ACTIVATION_FUNCTIONS", "activate"]

ACTIVATIONS: tuple[str, ...] = (
    "abs",
    "clamped",
    "cube",
    "exp",
    "gauss",
    "hat",
    "identity",
    "inv",
    "log",
    "relu",
    "sigmoid",
    "sin",
    "softplus",
    "square",
    "tanh",
)  # the original's neat activation_options, in its order
EXP_CLAMP = 60.0  # neat clamps exponent-like arguments to +-60
GAUSS_CLAMP = 3.4  # neat clamps the gauss argument to +-3.4
LOG_FLOOR = 1e-7  # neat's log(max(z, 1e-7))

Array = NDArray[np.float64]


def _clamp(z: Array, low: float, high: float) -> Array:
    # two ufuncs: np.clip's Python wrapper costs more than the arithmetic on small arrays
    return np.minimum(np.maximum(z, low), high)


def _sigmoid(z: Array) -> Array:
    return 1.0 / (1.0 + np.exp(-_clamp(5.0 * z, -EXP_CLAMP, EXP_CLAMP)))


def _tanh(z: Array) -> Array:
    return np.tanh(_clamp(2.5 * z, -EXP_CLAMP, EXP_CLAMP))


def _sin(z: Array) -> Array:
    return np.sin(_clamp(5.0 * z, -EXP_CLAMP, EXP_CLAMP))


def _gauss(z: Array) -> Array:
    return np.exp(-5.0 * _clamp(z, -GAUSS_CLAMP, GAUSS_CLAMP) ** 2)


def _relu(z: Array) -> Array:
    return np.where(z > 0.0, z, 0.0)


def _softplus(z: Array) -> Array:
    return 0.2 * np.log(1.0 + np.exp(_clamp(5.0 * z, -EXP_CLAMP, EXP_CLAMP)))


def _identity(z: Array) -> Array:
    return np.asarray(z, dtype=np.float64)


def _clamped(z: Array) -> Array:
    return _clamp(z, -1.0, 1.0)


def _inv(z: Array) -> Array:
    # neat returns 0 where 1/z raises (z == 0)
    safe = np.where(z == 0.0, 1.0, z)
    return np.where(z == 0.0, 0.0, 1.0 / safe)


def _log(z: Array) -> Array:
    return np.log(np.maximum(z, LOG_FLOOR))


def _exp(z: Array) -> Array:
    return np.exp(_clamp(z, -EXP_CLAMP, EXP_CLAMP))


def _abs(z: Array) -> Array:
    return np.abs(z)


def _hat(z: Array) -> Array:
    return np.maximum(0.0, 1.0 - np.abs(z))


def _square(z: Array) -> Array:
    return np.square(z)


def _cube(z: Array) -> Array:
    return np.power(z, 3.0)


ACTIVATION_FUNCTIONS: Mapping[str, Callable[[Array], Array]] = MappingProxyType(
    {
        "abs": _abs,
        "clamped": _clamped,
        "cube": _cube,
        "exp": _exp,
        "gauss": _gauss,
        "hat": _hat,
        "identity": _identity,
        "inv": _inv,
        "log": _log,
        "relu": _relu,
        "sigmoid": _sigmoid,
        "sin": _sin,
        "softplus": _softplus,
        "square": _square,
        "tanh": _tanh,
    }
)


def activate(name: str, z: Array) -> Array:
    """Apply activation ``name`` (one of :data:`ACTIVATIONS`) elementwise to ``z``."""
    return ACTIVATION_FUNCTIONS[name](z)
