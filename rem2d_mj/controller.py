"""Sine controllers: ``y(t) = A sin(w t + phi) + D`` per joint, the joint's target angle.

The original (Box2D) code advances an internal phase by ``w`` rad per control step and updates
the controller *before* each physics step, so the target used during control step ``k`` (counted
from 1) is ``A sin(k w + phi) + D``. rem2d-mj stores the frequency in rad/s instead of rad/step
(``w_step = w * CONTROL_DT``); the targets are the same numbers.

Targets are not clipped: the joint's limits (+-pi/2 about the build pose, ``JOINT_LIMIT``) bound
the angle, as in the original, whose motor keeps pushing towards a target past a limit (its
commanded speed is proportional to the whole error; see :mod:`rem2d_mj.servo`). A sine target
lies within +-``MAX_TARGET``.

Closed loop (beyond the paper, its Discussion's "sensory feedback loop"): three optional gains add
what the joint senses to the sine, ``A sin(w t + phi) + D + k_angle q + k_contact c + k_orient
theta``, where ``q`` is the joint's own angle (rad, 0 in the build pose), ``c`` is 1 while
the module it moves touches the ground and 0 otherwise, and ``theta`` is the root's orientation
(rad, wrapped to [-pi, pi]); :mod:`rem2d_mj.simulation` says when they are sensed. All three gains
default to 0, the paper's open-loop controller.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

__all__ = [
    "AMPLITUDE_RANGE",
    "CONTROL_DT",
    "FEEDBACK_GAINS",
    "FREQUENCY_RANGE",
    "GAIN_RANGE",
    "JOINT_LIMIT",
    "MAX_TARGET",
    "OFFSET_RANGE",
    "PHASE_RANGE",
    "SineController",
    "feedback_targets",
    "sine_parameters",
    "sine_targets",
    "sine_targets_of",
]

CONTROL_DT = 0.02  # s: the original's 50 Hz control (and Box2D) step
JOINT_LIMIT = math.pi / 2  # rad: the paper's maximum joint angle (the hinges' limits)
AMPLITUDE_RANGE = (0.0, 1.0)  # rad (the original's MAX_AMP)
PHASE_RANGE = (-1.0, 1.0)  # rad (the original's MAX_PHASE is 1 rad, not pi)
FREQUENCY_RANGE = (-5.0, 5.0)  # rad/s (the original's 0.1 rad per 0.02 s step)
OFFSET_RANGE = (-math.pi, math.pi)  # rad (the original's MAX_OFFSET; encodings clamp to angle/2)
MAX_TARGET = AMPLITUDE_RANGE[1] + OFFSET_RANGE[1]  # rad: the largest |target| of a sine controller
GAIN_RANGE = (-1.0, 1.0)  # closed-loop gains: rad/rad (angle, orientation) and rad (contact)
FEEDBACK_GAINS = ("angle_gain", "contact_gain", "orientation_gain")  # in the order of the law
_RANGES = (
    ("amplitude", AMPLITUDE_RANGE),
    ("phase", PHASE_RANGE),
    ("frequency", FREQUENCY_RANGE),
    ("offset", OFFSET_RANGE),
    *((gain, GAIN_RANGE) for gain in FEEDBACK_GAINS),
)  # SineController's fields and their ranges, for validate


@dataclass(frozen=True, slots=True)
class SineController:
    """Sine wave parameters of one joint: amplitude, phase, frequency (rad/s) and offset (rad).

    The three feedback gains (each in ``GAIN_RANGE``) make it closed loop; see the module docstring.
    """

    amplitude: float = 0.5
    phase: float = 0.0
    frequency: float = 0.0
    offset: float = 0.0
    angle_gain: float = 0.0
    contact_gain: float = 0.0
    orientation_gain: float = 0.0

    @property
    def gains(self) -> tuple[float, float, float]:
        """The feedback gains ``(k_angle, k_contact, k_orient)``."""
        return (self.angle_gain, self.contact_gain, self.orientation_gain)

    @property
    def has_feedback(self) -> bool:
        """Whether any feedback gain is non-zero (else the controller is the paper's open loop)."""
        return self.angle_gain != 0.0 or self.contact_gain != 0.0 or self.orientation_gain != 0.0

    def with_gains(self, gains: tuple[float, float, float]) -> SineController:
        """These sine parameters with the feedback gains ``(k_angle, k_contact, k_orient)``."""
        angle, contact, orientation = gains
        return replace(self, angle_gain=angle, contact_gain=contact, orientation_gain=orientation)

    def validate(self) -> list[tuple[str, str]]:
        """The problems with these parameters as (parameter, problem) pairs (empty if valid)."""
        for name, (low, high) in _RANGES:  # the common case first: floats in range (so finite)
            if type(getattr(self, name)) is not float or not low <= getattr(self, name) <= high:
                break
        else:
            return []
        problems = []
        for name, bounds in _RANGES:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                problems.append((name, f"expected a finite number, got {value!r}"))
            elif not bounds[0] <= value <= bounds[1]:
                problems.append((name, f"{value!r} is outside [{bounds[0]:.6g}, {bounds[1]:.6g}]"))
        return problems

    def clipped(self, max_offset: float = OFFSET_RANGE[1]) -> SineController:
        """These parameters clipped to their ranges; ``|offset| <= max_offset`` as well."""
        bound = min(max_offset, OFFSET_RANGE[1])
        return SineController(
            amplitude=min(max(self.amplitude, AMPLITUDE_RANGE[0]), AMPLITUDE_RANGE[1]),
            phase=min(max(self.phase, PHASE_RANGE[0]), PHASE_RANGE[1]),
            frequency=min(max(self.frequency, FREQUENCY_RANGE[0]), FREQUENCY_RANGE[1]),
            offset=min(max(self.offset, -bound), bound),
            angle_gain=min(max(self.angle_gain, GAIN_RANGE[0]), GAIN_RANGE[1]),
            contact_gain=min(max(self.contact_gain, GAIN_RANGE[0]), GAIN_RANGE[1]),
            orientation_gain=min(max(self.orientation_gain, GAIN_RANGE[0]), GAIN_RANGE[1]),
        )

    def to_dict(self) -> dict[str, float]:
        """JSON form; a gain is written only when it is non-zero (open-loop files are unchanged)."""
        out = {
            "amplitude": self.amplitude,
            "phase": self.phase,
            "frequency": self.frequency,
            "offset": self.offset,
        }
        for name, value in zip(FEEDBACK_GAINS, self.gains, strict=True):
            if value != 0.0:
                out[name] = value
        return out


def sine_targets(
    controllers: Sequence[SineController],
    n_steps: int,
    *,
    start: int = 1,
    dt: float = CONTROL_DT,
) -> np.ndarray:
    """Joint targets for control steps ``start … start + n_steps - 1``, shape (n_steps, n_joints).

    Step ``k`` uses time ``t = k * dt``.
    """
    if not controllers:
        return np.zeros((n_steps, 0))
    return sine_targets_of(sine_parameters(controllers), n_steps, start=start, dt=dt)


def sine_parameters(controllers: Sequence[SineController]) -> np.ndarray:
    """The controllers' ``(amplitude, phase, frequency, offset)``, shape (n_joints, 4), for
    :func:`sine_targets_of`."""
    return np.array([(c.amplitude, c.phase, c.frequency, c.offset) for c in controllers], dtype=np.float64)


def sine_targets_of(
    params: np.ndarray, n_steps: int, *, start: int = 1, dt: float = CONTROL_DT
) -> np.ndarray:
    """:func:`sine_targets` from :func:`sine_parameters` (at least one joint), shape (n_steps, n_joints).

    ``A sin(w t + phi) + D`` in place on one array, the parameters as contiguous rows (this runs at
    every evaluation): the same operations on the same numbers as the expression.
    """
    amplitude, phase, frequency, offset = np.ascontiguousarray(params.T)
    y = (np.arange(start, start + n_steps, dtype=np.float64) * dt)[:, None] * frequency
    y += phase
    np.sin(y, out=y)
    y *= amplitude
    y += offset
    return y


def feedback_targets(
    open_loop: np.ndarray,
    gains: np.ndarray,
    angles: np.ndarray,
    contacts: np.ndarray,
    orientation: float,
) -> np.ndarray:
    """Closed-loop joint targets of one control step, shape (n_joints,).

    Args:
        open_loop: the sine part ``A sin(w t + phi) + D``, shape (n_joints,).
        gains: ``(k_angle, k_contact, k_orient)`` per joint, shape (n_joints, 3).
        angles: each joint's angle in rad, shape (n_joints,).
        contacts: 1.0 where the module a joint moves touches the ground, else 0.0, shape (n_joints,).
        orientation: the root's orientation in rad, in [-pi, pi].
    """
    # in place: this runs once per control step
    y = open_loop + gains[:, 0] * angles
    y += gains[:, 1] * contacts
    y += gains[:, 2] * orientation
    return y
