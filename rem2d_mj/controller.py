"""Open-loop sine controllers: ``y(t) = A sin(w t + phi) + D`` per joint, clipped to +-pi/2.

The original (Box2D) code advances an internal phase by ``w`` rad per control step and updates
the controller *before* each physics step, so the target used during control step ``k`` (counted
from 1) is ``A sin(k w + phi) + D``. rem2d-mj stores the frequency in rad/s instead of rad/step
(``w_step = w * CONTROL_DT``); the targets are the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "AMPLITUDE_RANGE",
    "CONTROL_DT",
    "FREQUENCY_RANGE",
    "MAX_TARGET",
    "OFFSET_RANGE",
    "PHASE_RANGE",
    "SineController",
    "sine_targets",
]

CONTROL_DT = 0.02  # s: the original's 50 Hz control (and Box2D) step
MAX_TARGET = math.pi / 2  # rad: the paper's maximum joint angle; targets are clipped to +-this
AMPLITUDE_RANGE = (0.0, 1.0)  # rad (the original's MAX_AMP)
PHASE_RANGE = (-1.0, 1.0)  # rad (the original's MAX_PHASE is 1 rad, not pi)
FREQUENCY_RANGE = (-5.0, 5.0)  # rad/s (the original's 0.1 rad per 0.02 s step)
OFFSET_RANGE = (-math.pi, math.pi)  # rad (the original's MAX_OFFSET; encodings clamp to angle/2)


@dataclass(frozen=True, slots=True)
class SineController:
    """Sine wave parameters of one joint: amplitude, phase, frequency (rad/s) and offset (rad)."""

    amplitude: float = 0.5
    phase: float = 0.0
    frequency: float = 0.0
    offset: float = 0.0

    def validate(self, where: str) -> list[str]:
        """Return the problems with these parameters (empty if valid)."""
        problems = []
        for name, bounds in (
            ("amplitude", AMPLITUDE_RANGE),
            ("phase", PHASE_RANGE),
            ("frequency", FREQUENCY_RANGE),
            ("offset", OFFSET_RANGE),
        ):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                problems.append(f"{where}.{name}: expected a finite number, got {value!r}")
            elif not bounds[0] <= value <= bounds[1]:
                problems.append(f"{where}.{name}: {value!r} is outside [{bounds[0]:.6g}, {bounds[1]:.6g}]")
        return problems

    def clipped(self, max_offset: float = OFFSET_RANGE[1]) -> SineController:
        """These parameters clipped to their ranges; ``|offset| <= max_offset`` as well."""
        bound = min(max_offset, OFFSET_RANGE[1])
        return SineController(
            amplitude=min(max(self.amplitude, AMPLITUDE_RANGE[0]), AMPLITUDE_RANGE[1]),
            phase=min(max(self.phase, PHASE_RANGE[0]), PHASE_RANGE[1]),
            frequency=min(max(self.frequency, FREQUENCY_RANGE[0]), FREQUENCY_RANGE[1]),
            offset=min(max(self.offset, -bound), bound),
        )

    def to_dict(self) -> dict[str, float]:
        """JSON form."""
        return {
            "amplitude": self.amplitude,
            "phase": self.phase,
            "frequency": self.frequency,
            "offset": self.offset,
        }


def sine_targets(
    controllers: Sequence[SineController], n_steps: int, *, start: int = 1, dt: float = CONTROL_DT
) -> np.ndarray:
    """Joint targets for control steps ``start … start + n_steps - 1``, shape (n_steps, n_joints).

    Step ``k`` uses time ``t = k * dt``; targets are clipped to ``+-MAX_TARGET``.
    """
    n = len(controllers)
    if n == 0:
        return np.zeros((n_steps, 0))
    params = np.array(
        [(c.amplitude, c.phase, c.frequency, c.offset) for c in controllers], dtype=np.float64
    )
    t = (np.arange(start, start + n_steps, dtype=np.float64) * dt)[:, None]
    y = params[:, 0] * np.sin(t * params[:, 2] + params[:, 1]) + params[:, 3]
    return np.clip(y, -MAX_TARGET, MAX_TARGET)
