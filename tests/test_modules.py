"""Module geometry: the sites and child placement against hand-worked cases from the reference."""

from __future__ import annotations

import math

import pytest

from rem2d_mj.blueprint import Blueprint, Node
from rem2d_mj.modules import Disc, Rectangle, Site
from rem2d_mj.morphology import ROOT_X, ROOT_Z, place


def test_rectangle_sites_at_right_angle() -> None:
    box = Rectangle(0.6, 1.0, math.pi / 2)
    assert box.site(Site.TOP) == pytest.approx((0.0, 0.5, 0.0))
    # left turns by -angle: the ray points to local +x and leaves through the side at x = w/2
    x, z, turn = box.site(Site.LEFT)
    assert (x, z, turn) == pytest.approx((0.3, 0.0, -math.pi / 2), abs=1e-12)
    x, z, turn = box.site(Site.RIGHT)
    assert (x, z, turn) == pytest.approx((-0.3, 0.0, math.pi / 2), abs=1e-12)


def test_rectangle_site_at_quarter_pi_hits_the_corner() -> None:
    # reference §1.4: box 0.6 x 1.0, a = pi/4: the left site is at (+0.3, +0.3) from the centre
    x, z, _ = Rectangle(0.6, 1.0, math.pi / 4).site(Site.LEFT)
    assert (x, z) == pytest.approx((0.3, 0.3))


def test_rectangle_angle_pi_points_both_side_sites_down() -> None:
    box = Rectangle(0.8, 0.6, math.pi)
    for site in (Site.LEFT, Site.RIGHT):
        x, z, _ = box.site(site)
        assert (x, z) == pytest.approx((0.0, -0.3), abs=1e-12)


def test_disc_sites() -> None:
    disc = Disc(0.4, math.pi / 2)
    assert disc.site(Site.TOP)[:2] == pytest.approx((0.0, 0.4))
    assert disc.site(Site.LEFT)[:2] == pytest.approx((0.4, 0.0), abs=1e-12)
    assert disc.site(Site.RIGHT)[:2] == pytest.approx((-0.4, 0.0), abs=1e-12)
    # at angle pi both side sites coincide at the bottom, at 2 pi with the top
    assert Disc(0.4, math.pi).site(Site.LEFT)[:2] == pytest.approx((0.0, -0.4), abs=1e-12)
    assert Disc(0.4, 2 * math.pi).site(Site.RIGHT)[:2] == pytest.approx((0.0, 0.4), abs=1e-12)


def test_mass_and_inertia_from_area() -> None:
    box, disc = Rectangle(0.5, 1.0), Disc(0.5)
    assert box.mass == pytest.approx(0.5)
    assert box.inertia == pytest.approx(0.5 * (0.25 + 1.0) / 12)
    assert disc.mass == pytest.approx(math.pi * 0.25)
    assert disc.inertia == pytest.approx(disc.mass * 0.25 / 2)


def test_child_bottom_touches_site_and_child_turns_with_the_ray() -> None:
    bp = Blueprint(
        (
            Node(Rectangle(0.6, 1.0, math.pi / 2)),
            Node(Disc(0.3), parent=0, site=Site.LEFT),
            Node(Rectangle(0.5, 0.8), parent=0, site=Site.RIGHT),
            Node(Rectangle(0.5, 0.6), parent=0, site=Site.TOP),
            Node(Disc(0.25), parent=3, site=Site.TOP),
        )
    )
    m = {p.index: p for p in place(bp).modules}
    assert (m[0].x, m[0].z, m[0].angle) == (ROOT_X, ROOT_Z, 0.0)
    # left child: site at (+0.3, 0), disc centre one radius further along +x, turned -pi/2
    assert (m[1].joint_x, m[1].joint_z) == pytest.approx((ROOT_X + 0.3, ROOT_Z))
    assert (m[1].x, m[1].z, m[1].angle) == pytest.approx((ROOT_X + 0.6, ROOT_Z, -math.pi / 2))
    # right child: half its height beyond the site along -x
    assert (m[2].x, m[2].z, m[2].angle) == pytest.approx((ROOT_X - 0.7, ROOT_Z, math.pi / 2))
    # a chain upwards: top of the root at 7.5, 0.6 tall box centred 0.3 above, disc on its top
    assert (m[3].x, m[3].z) == pytest.approx((ROOT_X, ROOT_Z + 0.8))
    assert (m[4].x, m[4].z) == pytest.approx((ROOT_X, ROOT_Z + 1.1 + 0.25))


def test_rotated_parent_places_grandchild_in_world_frame() -> None:
    # a box hanging from the left site is turned -pi/2; its own top site then points along +x
    bp = Blueprint(
        (
            Node(Rectangle(0.6, 1.0, math.pi / 2)),
            Node(Rectangle(0.5, 0.8), parent=0, site=Site.LEFT),
            Node(Disc(0.3), parent=1, site=Site.TOP),
        )
    )
    m = {p.index: p for p in place(bp).modules}
    assert (m[2].x, m[2].z) == pytest.approx((ROOT_X + 0.3 + 0.8 + 0.3, ROOT_Z))
    assert m[2].angle == pytest.approx(-math.pi / 2)
