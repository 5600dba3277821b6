"""Module types of the creatures: rectangles and discs, their sites, mass and inertia.

Conventions used throughout rem2d-mj: SI units, angles in radians. The creatures live in the
MuJoCo x–z plane (x forward, z up); a planar angle is counter-clockwise in that plane as seen by
the side camera (which looks along +y), i.e. a rotation about the -y axis. "2D" y in the original
Box2D code is z here.

Each module has three connection sites, named as in the paper: ``top`` (along the module's local
up axis), ``left`` (the top ray turned by ``-angle``) and ``right`` (turned by ``+angle``), where
``angle`` is the module's side-site angle parameter. Sites carry the sign ``s`` of that turn
(left -1, top 0, right +1); the tree edit distance and the network encodings use the same sign.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = [
    "DENSITY",
    "DISC_ANGLE_RANGE",
    "DISC_RADIUS_RANGE",
    "Disc",
    "Module",
    "ModuleType",
    "RECT_ANGLE_RANGE",
    "RECT_SIZE_RANGE",
    "Rectangle",
    "SITES",
    "Site",
]

DENSITY = 1.0  # kg/m^2: Box2D density of every module (mass = area x density)
RECT_SIZE_RANGE = (0.5, 1.0)  # m: rectangle width and height
RECT_ANGLE_RANGE = (0.0, math.pi)  # rad: rectangle side-site angle
DISC_RADIUS_RANGE = (0.25, 0.5)  # m
DISC_ANGLE_RANGE = (math.pi / 4, 2 * math.pi)  # rad: disc side-site angle


class ModuleType(enum.StrEnum):
    """The two module shapes."""

    RECTANGLE = "rectangle"
    DISC = "disc"


class Site(enum.StrEnum):
    """A connection site of a module; ``sign`` is the direction of its turn from ``top``."""

    LEFT = "left"
    RIGHT = "right"
    TOP = "top"

    @property
    def sign(self) -> int:
        """-1 for left, +1 for right, 0 for top."""
        return _SITE_SIGN[self]


_SITE_SIGN = {Site.LEFT: -1, Site.RIGHT: 1, Site.TOP: 0}
SITES: tuple[Site, ...] = (Site.LEFT, Site.RIGHT, Site.TOP)  # the original's iteration order


def _clip(value: float, bounds: tuple[float, float]) -> float:
    return min(max(value, bounds[0]), bounds[1])


def _check(value: float, bounds: tuple[float, float]) -> str | None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        return f"expected a finite number, got {value!r}"
    if not bounds[0] <= value <= bounds[1]:
        return f"{value!r} is outside [{bounds[0]:.6g}, {bounds[1]:.6g}]"
    return None


def _problems(obj: object, ranges: Sequence[tuple[str, tuple[float, float]]]) -> list[tuple[str, str]]:
    for name, (low, high) in ranges:  # the common case first: floats in range (so finite)
        value = getattr(obj, name)
        if type(value) is not float or not low <= value <= high:
            break
    else:
        return []
    found = ((name, _check(getattr(obj, name), bounds)) for name, bounds in ranges)
    return [(name, problem) for name, problem in found if problem is not None]


@dataclass(frozen=True, slots=True)
class Rectangle:
    """A box module of ``width`` x ``height`` (m) whose side sites turn by ``angle`` (rad)."""

    width: float = 0.75
    height: float = 0.75
    angle: float = math.pi / 2

    type = ModuleType.RECTANGLE

    @property
    def area(self) -> float:
        """Area in m^2."""
        return self.width * self.height

    @property
    def mass(self) -> float:
        """Mass in kg."""
        return self.area * DENSITY

    @property
    def inertia(self) -> float:
        """Planar moment of inertia about the centre, kg m^2."""
        return self.mass * (self.width**2 + self.height**2) / 12.0

    @property
    def half_height(self) -> float:
        """Distance from the centre to the bottom point that touches the parent's site (m)."""
        return self.height / 2.0

    @property
    def cull_margin(self) -> float:
        """The original's "below terrain" margin: the full diagonal (a conservative bound)."""
        return math.hypot(self.width, self.height)

    def site(self, site: Site) -> tuple[float, float, float]:
        """Local (x, z, direction) of ``site``: where the site ray leaves the rectangle.

        The ray starts at the centre and points along ``pi/2 + sign * angle`` from the local +x
        axis; the returned direction is the site's orientation ``sign * angle`` (0 = local up).
        """
        turn = site.sign * self.angle
        ray = math.pi / 2 + turn
        c, s = math.cos(ray), math.sin(ray)
        hits = []
        if abs(s) > 1e-12:
            hits.append(self.height / 2.0 / abs(s))
        if abs(c) > 1e-12:
            hits.append(self.width / 2.0 / abs(c))
        dist = min(hits)
        return dist * c, dist * s, turn

    def validate(self) -> list[tuple[str, str]]:
        """The problems with this module's parameters as (parameter, problem) pairs (empty if valid)."""
        ranges = (("width", RECT_SIZE_RANGE), ("height", RECT_SIZE_RANGE), ("angle", RECT_ANGLE_RANGE))
        return _problems(self, ranges)

    def clipped(self) -> Rectangle:
        """This module with every parameter clipped to its range."""
        return Rectangle(
            _clip(self.width, RECT_SIZE_RANGE),
            _clip(self.height, RECT_SIZE_RANGE),
            _clip(self.angle, RECT_ANGLE_RANGE),
        )

    def to_dict(self) -> dict[str, object]:
        """JSON form."""
        return {"type": "rectangle", "width": self.width, "height": self.height, "angle": self.angle}


@dataclass(frozen=True, slots=True)
class Disc:
    """A disc module of ``radius`` (m) whose side sites turn by ``angle`` (rad)."""

    radius: float = 0.375
    angle: float = math.pi / 2

    type = ModuleType.DISC

    @property
    def area(self) -> float:
        """Area in m^2."""
        return math.pi * self.radius**2

    @property
    def mass(self) -> float:
        """Mass in kg."""
        return self.area * DENSITY

    @property
    def inertia(self) -> float:
        """Planar moment of inertia about the centre, kg m^2."""
        return self.mass * self.radius**2 / 2.0

    @property
    def half_height(self) -> float:
        """Distance from the centre to the bottom point that touches the parent's site (m)."""
        return self.radius

    @property
    def cull_margin(self) -> float:
        """The original's "below terrain" margin: the radius."""
        return self.radius

    def site(self, site: Site) -> tuple[float, float, float]:
        """Local (x, z, direction) of ``site`` on the rim, turned ``sign * angle`` from the top."""
        turn = site.sign * self.angle
        return -self.radius * math.sin(turn), self.radius * math.cos(turn), turn

    def validate(self) -> list[tuple[str, str]]:
        """The problems with this module's parameters as (parameter, problem) pairs (empty if valid)."""
        return _problems(self, (("radius", DISC_RADIUS_RANGE), ("angle", DISC_ANGLE_RANGE)))

    def clipped(self) -> Disc:
        """This module with every parameter clipped to its range."""
        return Disc(_clip(self.radius, DISC_RADIUS_RANGE), _clip(self.angle, DISC_ANGLE_RANGE))

    def to_dict(self) -> dict[str, object]:
        """JSON form."""
        return {"type": "disc", "radius": self.radius, "angle": self.angle}


Module = Rectangle | Disc
