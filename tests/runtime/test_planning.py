"""The separation planner on the paper's own geometry (Fig. 6 and Fig. 9), worked by hand.

Every scene is in the arm frame, metres, with the paper's defaults: r_gri = 17.5 mm, so
r_bot = r_cen = 35 mm, r_top = 52.5 mm, r_risk = 25.5 mm; offset_push = 1 mm, step_z = 15 mm.
"""

import math

import numpy as np
import pytest

from strawpick.runtime.picking_config import GripperConfig, PlannerConfig
from strawpick.runtime.planning.drag import (
    angular_gaps,
    drag_direction,
    drag_magnitude,
    ray_circle_intersections,
)
from strawpick.runtime.planning.groups import end_height, group_by_height
from strawpick.runtime.planning.layers import (
    isolation_by_layer,
    layer_geometry,
    layer_members,
)
from strawpick.runtime.planning.push import plan_stage1, push_vector
from strawpick.runtime.planning.stages import plan_scene
from strawpick.types import Box3D

G, P = GripperConfig(), PlannerConfig()
O = np.array([0.30, 0.05])
TARGET = Box3D([0.30, 0.05, 0.20], [0.03, 0.03, 0.04])  # bottom 0.18, top 0.22


def polar(deg: float, d: float) -> np.ndarray:
    return d * np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])


def berry(offset_xy, low_z, h=0.025) -> Box3D:
    return Box3D([O[0] + offset_xy[0], O[1] + offset_xy[1], low_z + h / 2], [0.025, 0.025, h])


def test_layer_geometry_has_the_papers_radii_and_heights():
    geom = layer_geometry(TARGET, G, P)
    assert geom.radius == pytest.approx({"bottom": 0.035, "central": 0.035, "top": 0.0525})
    assert geom.r_risk == pytest.approx(0.0255)
    assert geom.z_range["bottom"] == pytest.approx((0.10, 0.18))
    assert geom.z_range["central"] == pytest.approx((0.18, 0.22))
    assert geom.z_range["top"] == pytest.approx((0.22, 0.26))


# --- Fig. 9 --------------------------------------------------------------------------------
# Four obstacles around O; going clockwise from B1 (0 deg): B2 at 300 deg, B3 at 230 deg,
# B4 at 150 deg. The clockwise angles are theta2 = 60 (B1->B2), theta3 = 70 (B2->B3),
# theta4 = 80 (B3->B4) and theta1 = 150 deg (B4->B1), the entrance, whose clockwise end is B1.
FIG9 = [polar(0, 0.025), polar(300, 0.030), polar(230, 0.028), polar(150, 0.020)]


def test_fig9_entrance_theta_max_and_normalised_drag_vector():
    d = drag_direction(np.array(FIG9), fallback_xy=np.array([1.0, 0.0]))
    assert d.b_l == 0  # B_L = B1
    assert math.degrees(d.theta_max) == pytest.approx(150.0)
    # Eq. 3: OB1 / |OB1| = (1, 0) rotated counter-clockwise by 75 deg.
    assert d.unit == pytest.approx([0.25881905, 0.96592583])
    # Eq. 4: D_push = -r_bot D_drag_N = -0.035 (cos 75, sin 75).
    assert push_vector(d.unit, 0.035) == pytest.approx([-0.00905867, -0.03380740])


def test_fig9_intersections_and_drag_magnitude():
    u = np.array([math.cos(math.radians(75)), math.sin(math.radians(75))])
    hits = ray_circle_intersections(u, np.array(FIG9), 0.0255)
    # |t u - c|^2 = r^2  ->  t = u.c +- sqrt((u.c)^2 - |c|^2 + r^2), t >= 0 kept.
    # B1: u.c = 0.025 cos 75 = 0.0064705; disc = 0.0064705^2 - 0.025^2 + 0.0255^2 = 6.7117e-5;
    #     t = 0.0064705 + 0.0081925 = 0.0146630 (the other root is behind O).
    # B4: u.c = 0.020 cos 75 = 0.0051764; disc = 2.7704e-4; t = 0.0051764 + 0.0166447 = 0.0218210.
    # B2 (u.c = 0.030 cos 225 = -0.0212132) and B3 (u.c = 0.028 cos 155 = -0.0253766) lie
    # behind O: both roots negative, no E_i.
    assert hits == pytest.approx([0.0146630, 0.0218210], abs=1e-6)
    # Eq. 5: OE_max = 21.8 mm > r_gri -> capped at r_gri in the central layer; 2 r_gri = 35 mm
    # in the top layer does not cap it.
    assert drag_magnitude(hits, 1 * 0.0175) == pytest.approx(0.0175)
    assert drag_magnitude(hits, 2 * 0.0175) == pytest.approx(0.0218210, abs=1e-6)


def test_fig9_in_the_bottom_layer_gives_the_push_from_the_entrance():
    obstacles = [berry(c, 0.14) for c in FIG9]  # centres at 0.1525 m: bottom layer
    s1 = plan_stage1(TARGET, obstacles, G, P)
    assert s1.mode == "push"
    assert pytest.approx([0.30, 0.05, 0.179]) == s1.P1  # bottom 0.18 - offset_push
    # P0 = P1 - D_push: r_bot along the entrance's bisector at 75 deg.
    assert pytest.approx([0.30 + 0.00905867, 0.05 + 0.03380740, 0.179]) == s1.P0


# --- Fig. 6 --------------------------------------------------------------------------------
# Obstacle 1 under the target, left of it; 2 and 3 low in the central layer, left (one group);
# 4 higher in the central layer (its own group); 5 in the top layer.
FIG6 = [
    berry((-0.015, 0.0), 0.1475),  # 1: centre z 0.16, bottom layer
    berry((-0.020, 0.005), 0.185),  # 2: low_z 0.185
    berry((-0.018, -0.012), 0.192),  # 3: low_z 0.192 (7 mm above 2: same group)
    berry((0.010, 0.018), 0.205),  # 4: low_z 0.205 (13 mm above 3: a new group)
    berry((0.0, 0.020), 0.225),  # 5: centre z 0.2375, top layer
]


def test_fig6_layers():
    geom = layer_geometry(TARGET, G, P)
    assert layer_members(TARGET, FIG6, geom) == {"bottom": (0,), "central": (1, 2, 3), "top": (4,)}
    assert isolation_by_layer(TARGET, FIG6, geom) == {
        "bottom": False,
        "central": False,
        "top": False,
    }


def test_fig6_stage1_push_from_the_right():
    s1 = plan_scene(TARGET, FIG6, G, P).stage1
    # One obstacle at 180 deg: the gap is 360 deg, D_drag_N = (-1, 0) rotated by 180 = (1, 0);
    # D_push = -r_bot (1, 0) = (-0.035, 0): P0 on the right, pushing leftwards to P1.
    assert s1.mode == "push"
    assert s1.push == pytest.approx([-0.035, 0.0])
    assert pytest.approx([0.335, 0.05, 0.179]) == s1.P0
    assert pytest.approx([0.30, 0.05, 0.179]) == s1.P1


def test_fig6_stage2_two_groups_with_eq2_heights():
    plan = plan_scene(TARGET, FIG6, G, P)
    first, second = plan.stage2
    assert first.group == (1, 2) and second.group == (3,)
    # Group 1 by hand. Angles: obstacle 2 atan2(0.005, -0.020) = 165.964 deg, obstacle 3
    # atan2(-0.012, -0.018) = 213.690 deg. Gaps: 47.726 deg (2 -> 3) and 312.274 deg (3 -> 2):
    # B_L = obstacle 3, D_drag_N at 213.690 + 156.137 = 9.827 deg.
    a2 = math.atan2(0.005, -0.020)
    a3 = math.atan2(-0.012, -0.018) + 2 * math.pi
    theta = 2 * math.pi - (a3 - a2)
    ang = a3 + theta / 2
    u = np.array([math.cos(ang), math.sin(ang)])
    assert math.degrees(first.theta_max) == pytest.approx(312.274, abs=1e-3)
    # Intersections with the risk circles (both contain O, so one exit each):
    # obstacle 2: t = u.c + sqrt((u.c)^2 - |c|^2 + r^2)
    ts = []
    for c in ((-0.020, 0.005), (-0.018, -0.012)):
        p = u @ np.array(c)
        ts.append(p + math.sqrt(p * p - (c[0] ** 2 + c[1] ** 2) + 0.0255**2))
    assert first.intersections == pytest.approx(sorted(ts))
    assert max(ts) == pytest.approx(0.005244, abs=1e-6)  # < r_gri: not capped
    assert first.drag == pytest.approx(max(ts) * u)
    # Eq. 2: upp_gro_z - gro_high_z = 0.205 - 0.192 = 13 mm <= step_z -> end_z = 0.205 - 0.001.
    assert pytest.approx([0.30, 0.05, 0.185]) == first.A  # the lowest obstacle's bottom
    assert pytest.approx([0.30 + first.drag[0], 0.05 + first.drag[1], 0.185]) == first.B
    assert pytest.approx([first.B[0], first.B[1], 0.204]) == first.C
    assert pytest.approx([0.30, 0.05, 0.204]) == first.D  # back on the centre line
    # Group 2 (obstacle 4 alone, the last group): end_z = 0.205 + step_z / 2 = 0.2125; the drag
    # points straight away from it, as far as its risk circle's exit: r_risk - |OB4|.
    d4 = math.hypot(0.010, 0.018)
    assert pytest.approx([0.30, 0.05, 0.205]) == second.A
    assert second.drag == pytest.approx(-(0.0255 - d4) * np.array([0.010, 0.018]) / d4)
    assert pytest.approx([0.30, 0.05, 0.2125]) == second.D


def test_fig6_stage3_drags_away_from_obstacle_5():
    (top,) = plan_scene(TARGET, FIG6, G, P).stage3
    # Obstacle 5 at (0, 0.020): drag along -y by r_risk - 0.020 = 5.5 mm (< 2 r_gri).
    assert top.layer == "top" and top.group == (4,)
    assert top.drag == pytest.approx([0.0, -0.0055])
    # A at the target's top (the stage-2 end 0.2125 is lower; obstacle 5 starts at 0.225),
    # C and D at Eq. 2's single-group height 0.225 + 0.0075.
    assert pytest.approx([0.30, 0.05, 0.22]) == top.A
    assert pytest.approx([0.30, 0.0445, 0.2325]) == top.C
    assert pytest.approx([0.30, 0.05, 0.2325]) == top.D


def test_isolated_and_direct_modes():
    assert plan_stage1(TARGET, [], G, P).mode == "isolated"
    s1 = plan_stage1(TARGET, [berry((0.0, 0.02), 0.225)], G, P)
    assert s1.mode == "direct" and s1.P0 is None and s1.push is None
    assert pytest.approx([0.30, 0.05, 0.149]) == s1.P1  # P1,l: 30 mm below P1
    assert not s1.open_wide
    # A bottom obstacle inside the layer but outside the risk circle: no push either.
    s1 = plan_stage1(TARGET, [berry((0.030, 0.0), 0.14)], G, P)
    assert s1.mode == "direct"


def test_edge_cases_of_eq3():
    fb = np.array([0.0, -1.0])
    # one obstacle: straight away from it
    assert drag_direction(np.array([[0.01, 0.0]]), fb).unit == pytest.approx([-1.0, 0.0])
    # two at the same angle act as one
    same = drag_direction(np.array([[0.02, 0.02], [0.01, 0.01]]), fb)
    assert same.unit == pytest.approx([-(2**-0.5), -(2**-0.5)])
    assert same.b_l == 0  # the farther one ends the tied run
    # an obstacle at the centre is left out of the angles ...
    mixed = drag_direction(np.array([[0.0, 0.0], [0.0, 0.01]]), fb)
    assert mixed.unit == pytest.approx([0.0, -1.0]) and mixed.b_l == 1
    # ... and when it is the only one the fallback direction is used
    alone = drag_direction(np.array([[0.0, 0.0]]), np.array([3.0, 4.0]))
    assert alone.unit == pytest.approx([0.6, 0.8]) and alone.b_l is None
    # no obstacle on the drag ray: no intersection, no drag
    assert ray_circle_intersections(np.array([1.0, 0.0]), np.array([[-0.1, 0.0]]), 0.0255).size == 0
    assert drag_magnitude(np.array([]), 0.0175) == 0.0
    assert angular_gaps(np.array([1.0])) == pytest.approx([2 * math.pi])


def test_obstacle_at_the_target_centre_drags_towards_the_arm():
    plan = plan_scene(TARGET, [berry((0.0, 0.0), 0.19)], G, P)
    (rnd,) = plan.stage2
    towards_base = -TARGET.center[:2] / np.linalg.norm(TARGET.center[:2])
    # its risk circle contains O: one exit at r_risk, capped at r_gri
    assert rnd.drag == pytest.approx(0.0175 * towards_base)


def test_eq1_groups_and_eq2_end_heights():
    low = np.array([0.205, 0.185, 0.192, 0.240, 0.249])
    assert group_by_height(low, 0.010) == [(1, 2), (0,), (3, 4)]
    # upper group 13 mm above: within step_z -> just under it
    assert end_height(low[[1, 2]], low[[0]], 0.015, 0.001) == pytest.approx(0.204)
    # upper group 35 mm above: gro_high_z + step_z / 2
    assert end_height(low[[0]], low[[3, 4]], 0.015, 0.001) == pytest.approx(0.2125)
    # no upper group
    assert end_height(low[[3, 4]], None, 0.015, 0.001) == pytest.approx(0.2565)


def test_obstacle_extent_keeps_delta_clear_of_the_obstacle_surface():
    from dataclasses import replace

    from strawpick.runtime.picking_config import PickingConfig, planner_for

    beside = [berry((0.030, 0.0), 0.19)]  # 30 mm away, radius 12.5 mm: 17.5 mm to its surface
    assert plan_scene(TARGET, beside, G, P).stage2 == ()  # as centroids: outside r_risk
    extent = replace(P, obstacle_extent=True)
    (rnd,) = plan_scene(TARGET, beside, G, extent).stage2
    # risk radius 25.5 + 12.5 = 38 mm around its centre: drag straight away by 38 - 30 = 8 mm,
    # after which the ring (17.5 mm) is 8 mm = delta clear of the obstacle's surface.
    assert rnd.drag == pytest.approx([-0.008, 0.0])
    # an obstacle whose body reaches into the bottom cylinder belongs to it
    reaching = [berry((0.045, 0.0), 0.14)]  # centre 45 mm > r_bot, surface at 32.5 mm
    assert layer_members(TARGET, reaching, layer_geometry(TARGET, G, P))["bottom"] == ()
    assert layer_members(TARGET, reaching, layer_geometry(TARGET, G, extent))["bottom"] == (0,)
    # unset, the method decides: only hybrid_plus plans with extents
    assert planner_for(PickingConfig(method="hybrid_plus")).obstacle_extent is True
    assert planner_for(PickingConfig(method="hybrid")).obstacle_extent is False
    off = PickingConfig(method="hybrid_plus", planner=replace(P, obstacle_extent=False))
    assert planner_for(off).obstacle_extent is False
