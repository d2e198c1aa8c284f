"""Ray casting, clearance, mover loops and kinematics against analytic numbers."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from morlnav.sim import core
from morlnav.sim import geometry as geo
from morlnav.sim.params import make_params

HALF = 2.35
MOVERS_JSON = Path("/work/shared/data/stage_b_movers.json")
if not MOVERS_JSON.exists():  # the package ships the same file
    MOVERS_JSON = Path(__file__).resolve().parents[1] / "src/morlnav/data/stage_b_movers.json"
NO_MOVERS = jnp.zeros((0, 2), jnp.float32)


@pytest.fixture(scope="module")
def empty_params():
    return make_params("empty", lidar_noise=0.0)


@pytest.fixture(scope="module")
def b_params():
    return make_params("B", lidar_noise=0.0, random_mover_phase=False)


def _dirs(*angles):
    return jnp.array([[math.cos(a), math.sin(a)] for a in angles], jnp.float32)


def _ranges(params, pos, heading, movers=NO_MOVERS):
    r = core.lidar_ranges(None, params, jnp.asarray(pos, jnp.float32), jnp.float32(heading), movers)
    return np.asarray(r, np.float64)


def _wall_distance(x, y, angle, half=HALF):
    """Hand-worked distance from (x, y) inside the square to the wall along ``angle``."""
    c, s = math.cos(angle), math.sin(angle)
    ts = []
    if abs(c) > 1e-9:
        ts.append(((half if c > 0 else -half) - x) / c)
    if abs(s) > 1e-9:
        ts.append(((half if s > 0 else -half) - y) / s)
    return min(ts)


# ----------------------------------------------------------------------------- LiDAR / arena


def test_beam_angles_are_ccw_from_ahead(empty_params):
    ang = np.asarray(core.beam_angles(empty_params))
    assert ang.shape == (40,)
    np.testing.assert_allclose(ang, np.arange(40) * 2 * np.pi / 40, atol=1e-6)
    assert ang[10] == pytest.approx(np.pi / 2, abs=1e-6)


def test_centre_heading_zero_reads_half_width_on_axes(empty_params):
    r = _ranges(empty_params, (0.0, 0.0), 0.0)
    for beam in (0, 10, 20, 30):
        assert r[beam] == pytest.approx(2.35, abs=1e-5)
    # beam 5 is at 45 deg: the corner, 2.35 * sqrt(2) = 3.3234 (< 3.5 max range)
    assert r[5] == pytest.approx(2.35 * math.sqrt(2), abs=1e-5)
    # beam 1 at 9 deg hits the x = 2.35 face: 2.35 / cos(9 deg)
    assert r[1] == pytest.approx(2.35 / math.cos(math.radians(9)), abs=1e-5)


def test_offset_pose_reads_each_face(empty_params):
    r = _ranges(empty_params, (1.0, 0.5), 0.0)
    assert r[0] == pytest.approx(1.35, abs=1e-5)  # +x face
    assert r[10] == pytest.approx(1.85, abs=1e-5)  # +y face
    assert r[20] == pytest.approx(3.35, abs=1e-5)  # -x face
    assert r[30] == pytest.approx(2.85, abs=1e-5)  # -y face
    # beam 5 (45 deg): x face at 1.35 / cos45 = 1.9092 comes before y face at 1.85 / sin45
    assert r[5] == pytest.approx(1.35 * math.sqrt(2), abs=1e-5)
    # beam 15 (135 deg): -x face at 3.35/cos45 = 4.74, +y face at 1.85/sin45 = 2.616
    assert r[15] == pytest.approx(1.85 * math.sqrt(2), abs=1e-5)


@pytest.mark.parametrize("pose", [(0.3, -1.2, 0.7), (-2.0, 1.9, -2.5), (1.7, 1.7, math.pi / 4)])
def test_all_beams_match_hand_wall_distances(empty_params, pose):
    x, y, th = pose
    r = _ranges(empty_params, (x, y), th)
    expected = [
        min(max(_wall_distance(x, y, th + k * 2 * math.pi / 40), 0.12), 3.5) for k in range(40)
    ]
    np.testing.assert_allclose(r, expected, atol=2e-5)


def test_heading_rotates_the_scan(empty_params):
    # heading pi/2 at (1, 0.5): beam 0 now looks at +y (1.85), beam 30 looks at +x (1.35)
    r = _ranges(empty_params, (1.0, 0.5), math.pi / 2)
    assert r[0] == pytest.approx(1.85, abs=1e-5)
    assert r[30] == pytest.approx(1.35, abs=1e-5)
    assert r[10] == pytest.approx(3.35, abs=1e-5)


def test_lidar_clips_to_min_and_max(empty_params):
    # 5 cm from the +x wall: true range 0.05 -> 0.12
    r = _ranges(empty_params, (2.30, 0.0), 0.0)
    assert r[0] == pytest.approx(0.12, abs=1e-6)
    # from (-2, -2) the diagonal to the far corner is 4.35*sqrt(2) = 6.15 -> 3.5
    r = _ranges(empty_params, (-2.0, -2.0), math.pi / 4)
    assert r[0] == pytest.approx(3.5, abs=1e-6)
    assert r.min() >= 0.12 and r.max() <= 3.5
    # inside a mover the true distance is 0 -> every beam reads 0.12
    params_b = make_params("B", lidar_noise=0.0)
    r = _ranges(params_b, (0.0, 0.0), 0.0, movers=jnp.array([[0.05, 0.0]], jnp.float32))
    np.testing.assert_allclose(r, 0.12, atol=1e-6)


def test_lidar_sees_a_mover_in_front():
    params_b = make_params("B", lidar_noise=0.0)
    movers = jnp.array([[1.0, 0.0]], jnp.float32)  # radius 0.16 in stage B
    r = _ranges(params_b, (0.0, 0.0), 0.0, movers=movers)
    assert r[0] == pytest.approx(0.84, abs=1e-5)
    assert r[20] == pytest.approx(2.35, abs=1e-5)  # behind: the wall


def test_lidar_noise_is_gaussian_with_sigma():
    import jax

    params = make_params("empty", lidar_noise=0.01)
    r = core.lidar_ranges(jax.random.key(3), params, jnp.zeros(2), jnp.float32(0.0), NO_MOVERS)
    err = np.asarray(r) - _ranges(make_params("empty", lidar_noise=0.0), (0.0, 0.0), 0.0)
    assert np.any(err != 0.0)
    assert np.abs(err).max() < 0.05  # 5 sigma
    assert 0.004 < err.std() < 0.02


def test_ray_arena_direct():
    d = geo.ray_arena(jnp.array([0.5, -1.0]), _dirs(0.0, math.pi / 2, math.pi, -math.pi / 2), 2.0)
    np.testing.assert_allclose(np.asarray(d), [1.5, 3.0, 2.5, 1.0], atol=1e-5)


# ----------------------------------------------------------------------------- circles


def test_ray_circles_hit_miss_inside_tangent():
    c = jnp.array([[2.0, 0.0]], jnp.float32)
    rad = jnp.array([0.5], jnp.float32)
    o = jnp.zeros(2, jnp.float32)
    d = np.asarray(geo.ray_circles(o, _dirs(0.0, math.pi / 2, math.pi), c, rad))
    assert d[0] == pytest.approx(1.5, abs=1e-6)
    assert np.isinf(d[1])  # perpendicular: miss
    assert np.isinf(d[2])  # circle behind the ray
    # origin inside -> 0 in every direction
    d = np.asarray(geo.ray_circles(jnp.array([2.1, 0.0]), _dirs(0.0, 1.0, 3.0), c, rad))
    np.testing.assert_array_equal(d, 0.0)
    # off-axis: circle (2, 0.3) r 0.5 -> 2 - sqrt(0.25 - 0.09) = 1.6
    d = geo.ray_circles(o, _dirs(0.0), jnp.array([[2.0, 0.3]]), rad)
    assert float(d[0]) == pytest.approx(1.6, abs=1e-5)
    # tangent: circle (2, 0.5) r 0.5 touched at x = 2
    d = geo.ray_circles(o, _dirs(0.0), jnp.array([[2.0, 0.5]]), rad)
    assert float(d[0]) == pytest.approx(2.0, abs=1e-5)
    # just outside tangency: miss
    d = geo.ray_circles(o, _dirs(0.0), jnp.array([[2.0, 0.51]]), rad)
    assert np.isinf(float(d[0]))


def test_ray_circles_nearest_of_several_and_empty():
    centers = jnp.array([[3.0, 0.0], [1.0, 0.0], [-1.0, 0.0]], jnp.float32)
    radii = jnp.array([0.5, 0.2, 0.3], jnp.float32)
    d = np.asarray(geo.ray_circles(jnp.zeros(2), _dirs(0.0, math.pi), centers, radii))
    np.testing.assert_allclose(d, [0.8, 0.7], atol=1e-6)
    d = geo.ray_circles(jnp.zeros(2), _dirs(0.0, 1.0), jnp.zeros((0, 2)), jnp.zeros((0,)))
    assert d.shape == (2,) and np.all(np.isinf(np.asarray(d)))


# ----------------------------------------------------------------------------- boxes

BOX = jnp.array([[1.0, 0.0, 0.2, 0.3]], jnp.float32)  # x in [0.8, 1.2], y in [-0.3, 0.3]


def test_ray_boxes_face_hits():
    d = np.asarray(geo.ray_boxes(jnp.zeros(2), _dirs(0.0, math.radians(10), math.radians(20)), BOX))
    assert d[0] == pytest.approx(0.8, abs=1e-6)
    # 10 deg: crosses x = 0.8 at y = 0.141 (< 0.3): 0.8 / cos(10 deg)
    assert d[1] == pytest.approx(0.8 / math.cos(math.radians(10)), abs=1e-5)
    # 20 deg: y at x = 0.8 is 0.2912 (< 0.3): still the left face
    assert d[2] == pytest.approx(0.8 / math.cos(math.radians(20)), abs=1e-5)


def test_ray_boxes_misses_and_grazes():
    o = jnp.zeros(2)
    # 25 deg: y at x = 0.8 is 0.373 > 0.3 and rising: passes above the box
    d = np.asarray(geo.ray_boxes(o, _dirs(math.radians(25), math.pi, math.pi / 2), BOX))
    assert np.isinf(d).all()  # above, behind, perpendicular
    # parallel rays just inside / outside the top face y = 0.3
    d_in = geo.ray_boxes(jnp.array([0.0, 0.299]), _dirs(0.0), BOX)
    d_out = geo.ray_boxes(jnp.array([0.0, 0.301]), _dirs(0.0), BOX)
    assert float(d_in[0]) == pytest.approx(0.8, abs=1e-6)
    assert np.isinf(float(d_out[0]))
    # a ray along the face line itself touches the box at 0.8 or misses: never anything else
    d_edge = float(geo.ray_boxes(jnp.array([0.0, 0.3]), _dirs(0.0), BOX)[0])
    assert d_edge == pytest.approx(0.8, abs=1e-6) or np.isinf(d_edge)


def test_ray_boxes_inside_diagonal_nearest_empty():
    d = geo.ray_boxes(jnp.array([1.1, 0.1]), _dirs(0.0, 2.0), BOX)
    np.testing.assert_array_equal(np.asarray(d), 0.0)
    # diagonal into the corner (0.8, 0.8) of box (1, 1) half 0.2: 0.8 * sqrt 2
    d = geo.ray_boxes(jnp.zeros(2), _dirs(math.pi / 4), jnp.array([[1.0, 1.0, 0.2, 0.2]]))
    assert float(d[0]) == pytest.approx(0.8 * math.sqrt(2), abs=1e-5)
    # from above, downwards onto the top face y = 0.3
    d = geo.ray_boxes(jnp.array([1.0, 2.0]), _dirs(-math.pi / 2), BOX)
    assert float(d[0]) == pytest.approx(1.7, abs=1e-5)
    two = jnp.array([[2.0, 0.0, 0.1, 0.1], [1.0, 0.0, 0.2, 0.3]], jnp.float32)
    assert float(geo.ray_boxes(jnp.zeros(2), _dirs(0.0), two)[0]) == pytest.approx(0.8, abs=1e-6)
    d = geo.ray_boxes(jnp.zeros(2), _dirs(0.0, 1.0), jnp.zeros((0, 4)))
    assert d.shape == (2,) and np.all(np.isinf(np.asarray(d)))


def test_lidar_in_box_stage():
    from morlnav.sim.stage import stage_from_dict

    stage = stage_from_dict(
        {"name": "onebox", "static_boxes": [{"center": [1.0, 0.0], "half_size": [0.2, 0.3]}]}
    )
    p = make_params(stage, lidar_noise=0.0)
    r = _ranges(p, (0.0, 0.0), 0.0)
    assert r[0] == pytest.approx(0.8, abs=1e-6)
    assert r[20] == pytest.approx(2.35, abs=1e-5)


# ----------------------------------------------------------------------------- clearance


def test_clearance_boxes_outside_face_corner_inside():
    c = lambda x, y: float(geo.clearance_boxes(jnp.array([x, y], jnp.float32), BOX))  # noqa: E731
    assert c(0.0, 0.0) == pytest.approx(0.8, abs=1e-6)  # face
    assert c(1.0, 1.0) == pytest.approx(0.7, abs=1e-6)  # top face
    assert c(1.5, 0.7) == pytest.approx(math.hypot(0.3, 0.4), abs=1e-6)  # corner: 0.5
    assert c(0.5, -0.5) == pytest.approx(math.hypot(0.3, 0.2), abs=1e-6)
    assert c(1.05, 0.1) == pytest.approx(-0.15, abs=1e-6)  # inside: -(dist to nearest face)
    assert c(1.0, 0.0) == pytest.approx(-0.2, abs=1e-6)
    assert c(1.0, 0.25) == pytest.approx(-0.05, abs=1e-6)
    assert np.isinf(float(geo.clearance_boxes(jnp.zeros(2), jnp.zeros((0, 4)))))


def test_clearance_circles_and_arena():
    p = jnp.zeros(2, jnp.float32)
    centers = jnp.array([[3.0, 4.0], [0.0, 2.0]], jnp.float32)
    radii = jnp.array([1.0, 0.5], jnp.float32)
    assert float(geo.clearance_circles(p, centers, radii)) == pytest.approx(1.5, abs=1e-6)
    assert float(geo.clearance_circles(jnp.array([0.0, 1.9]), centers, radii)) == pytest.approx(
        -0.4, abs=1e-6
    )
    assert float(geo.clearance_arena(jnp.array([1.0, -2.0]), 2.35)) == pytest.approx(0.35, abs=1e-6)
    assert float(geo.clearance_arena(jnp.array([2.5, 0.0]), 2.35)) == pytest.approx(-0.15, abs=1e-6)


def test_static_clearance_combines_walls_and_boxes(empty_params):
    from morlnav.sim.stage import stage_from_dict

    stage = stage_from_dict(
        {"name": "onebox", "static_boxes": [{"center": [1.0, 0.0], "half_size": [0.2, 0.3]}]}
    )
    p = make_params(stage, lidar_noise=0.0)
    assert float(core.static_clearance(p, jnp.array([0.0, 0.0]))) == pytest.approx(0.8, abs=1e-6)
    assert float(core.static_clearance(p, jnp.array([0.0, 2.0]))) == pytest.approx(0.35, abs=1e-6)
    assert float(core.static_clearance(empty_params, jnp.array([0.0, 0.0]))) == pytest.approx(2.35)


def test_wrap_angle():
    raw = jnp.array([0.0, 3 * math.pi / 2, -3 * math.pi / 2, 7.0, math.pi])
    a = np.asarray(geo.wrap_angle(raw))
    np.testing.assert_allclose(a, [0.0, -math.pi / 2, math.pi / 2, 7.0 - 2 * math.pi, -math.pi],
                               atol=1e-5)


# ----------------------------------------------------------------------------- movers


def _json_movers():
    return json.loads(MOVERS_JSON.read_text())["movers"]


def _loop_position(m, t):
    """Hand interpolation of a JSON mover loop at its own clock ``t``."""
    kf = m["keyframes_t_x_y"]
    tau = t % m["period_s"]
    for (t0, x0, y0), (t1, x1, y1) in zip(kf, kf[1:], strict=False):
        if t0 <= tau <= t1:
            f = (tau - t0) / (t1 - t0)
            return x0 + f * (x1 - x0), y0 + f * (y1 - y0)
    raise AssertionError("keyframes must reach the period")


def _movers_at(params, phase, t):
    return np.asarray(core.mover_positions(params, jnp.asarray(phase, jnp.float32), jnp.float32(t)))


def test_stage_b_matches_json_loops(b_params):
    movers = _json_movers()
    assert b_params.n_movers == len(movers) == 6
    np.testing.assert_allclose(np.asarray(b_params.mover_period), [m["period_s"] for m in movers])
    np.testing.assert_allclose(np.asarray(b_params.mover_radius), [m["radius"] for m in movers])


def test_movers_at_keyframes_and_midpoints(b_params):
    zeros = np.zeros(6)
    for i, m in enumerate(_json_movers()):
        kf = m["keyframes_t_x_y"]
        for (t0, x0, y0), (t1, x1, y1) in zip(kf, kf[1:], strict=False):
            np.testing.assert_allclose(_movers_at(b_params, zeros, t0)[i], [x0, y0], atol=1e-5)
            mid = 0.5 * (t0 + t1)
            np.testing.assert_allclose(
                _movers_at(b_params, zeros, mid)[i], [(x0 + x1) / 2, (y0 + y1) / 2], atol=1e-5
            )
            # a quarter of the way
            q = t0 + 0.25 * (t1 - t0)
            np.testing.assert_allclose(
                _movers_at(b_params, zeros, q)[i],
                [x0 + 0.25 * (x1 - x0), y0 + 0.25 * (y1 - y0)], atol=1e-5,
            )


def test_mover1_hand_numbers(b_params):
    # mover1: [0, 2, 2] -> [10, 1.5, 1] -> [50, -1.5, 1]
    np.testing.assert_allclose(_movers_at(b_params, np.zeros(6), 5.0)[0], [1.75, 1.5], atol=1e-5)
    np.testing.assert_allclose(_movers_at(b_params, np.zeros(6), 30.0)[0], [0.0, 1.0], atol=1e-5)


def test_movers_wrap_at_period(b_params):
    movers = _json_movers()
    zeros = np.zeros(6)
    for i, m in enumerate(movers):
        period = m["period_s"]
        start = m["keyframes_t_x_y"][0][1:]
        np.testing.assert_allclose(_movers_at(b_params, zeros, period)[i], start, atol=1e-5)
        np.testing.assert_allclose(_movers_at(b_params, zeros, 2 * period)[i], start, atol=1e-5)
        # one period plus 5 s equals 5 s
        np.testing.assert_allclose(
            _movers_at(b_params, zeros, period + 5.0)[i], _loop_position(m, 5.0), atol=1e-4
        )
        # just before the period: close to the loop's closing keyframe (the start)
        np.testing.assert_allclose(
            _movers_at(b_params, zeros, period - 0.5)[i], _loop_position(m, period - 0.5),
            atol=1e-4,
        )


def test_movers_phase_offset(b_params):
    movers = _json_movers()
    phase = np.array([10.0, 25.0, 100.0, 169.0, 7.5, 0.0])
    for t in (0.0, 3.0, 40.0, 200.0):
        got = _movers_at(b_params, phase, t)
        for i, m in enumerate(movers):
            np.testing.assert_allclose(got[i], _loop_position(m, phase[i] + t), atol=1e-4)
    # mover1 with phase 10 at t = 0 sits on keyframe [10, 1.5, 1]
    np.testing.assert_allclose(_movers_at(b_params, phase, 0.0)[0], [1.5, 1.0], atol=1e-5)


def test_no_movers_gives_empty(empty_params):
    out = core.mover_positions(empty_params, jnp.zeros((0,)), jnp.float32(3.0))
    assert out.shape == (0, 2)


# ----------------------------------------------------------------------------- kinematics


def _closed_form(x, y, th, v, w, h):
    if w == 0.0:
        return x + v * h * math.cos(th), y + v * h * math.sin(th), th
    return (
        x + v / w * (math.sin(th + w * h) - math.sin(th)),
        y - v / w * (math.cos(th + w * h) - math.cos(th)),
        th + w * h,
    )


@pytest.mark.parametrize(
    "x,y,th,v,w,h",
    [
        (0.0, 0.0, 0.0, 0.22, 2.0, 0.1),
        (0.5, -1.0, 1.0, 0.11, -1.5, 0.5),
        (-1.2, 0.3, -2.5, 0.2, 0.7, 0.25),
        (1.0, 1.0, 3.0, 0.05, -2.0, 1.3),
        (0.0, 0.0, 0.4, 0.22, 1e-3, 0.1),
        (0.0, 0.0, -0.4, 0.22, 0.5, 4.0),
    ],
)
def test_unicycle_closed_form(x, y, th, v, w, h):
    pos, head = core.unicycle(jnp.array([x, y], jnp.float32), jnp.float32(th), jnp.float32(v),
                              jnp.float32(w), jnp.float32(h))
    ex, ey, eth = _closed_form(x, y, th, v, w, h)
    np.testing.assert_allclose(np.asarray(pos), [ex, ey], atol=2e-6)
    # the heading is wrapped to [-pi, pi)
    assert float(head) == pytest.approx(math.remainder(eth, 2 * math.pi), abs=2e-6)
    assert -math.pi <= float(head) < math.pi


@pytest.mark.parametrize("th", [0.0, 0.9, -2.0, math.pi / 2])
def test_unicycle_straight_line(th):
    pos, head = core.unicycle(jnp.array([0.1, -0.2]), jnp.float32(th), jnp.float32(0.22),
                              jnp.float32(0.0), jnp.float32(0.5))
    np.testing.assert_allclose(
        np.asarray(pos), [0.1 + 0.11 * math.cos(th), -0.2 + 0.11 * math.sin(th)], atol=1e-6
    )
    assert float(head) == pytest.approx(th, abs=1e-6)
    assert np.all(np.isfinite(np.asarray(pos)))


def test_unicycle_full_circle_returns_to_start():
    # omega * h = 2 pi: one full circle of radius v / omega
    pos, head = core.unicycle(jnp.array([0.7, -0.4]), jnp.float32(0.3), jnp.float32(0.2),
                              jnp.float32(2.0), jnp.float32(math.pi))
    np.testing.assert_allclose(np.asarray(pos), [0.7, -0.4], atol=1e-6)
    assert float(geo.wrap_angle(head - 0.3)) == pytest.approx(0.0, abs=1e-5)
    # half a circle: diametrically opposite, 2 v / omega = 0.2 m to the left of heading 0
    pos, _ = core.unicycle(jnp.zeros(2), jnp.float32(0.0), jnp.float32(0.2),
                           jnp.float32(2.0), jnp.float32(math.pi / 2))
    np.testing.assert_allclose(np.asarray(pos), [0.0, 0.2], atol=1e-6)


def test_action_to_velocity_mapping(empty_params):
    for a, (v, w) in {(-1.0, 0.0): (0.0, 0.0), (1.0, 1.0): (0.22, 2.0), (0.0, -0.5): (0.11, -1.0),
                      (5.0, -7.0): (0.22, -2.0), (math.nan, math.nan): (0.11, 0.0),
                      (-math.inf, math.inf): (0.0, 2.0)}.items():
        _, gv, gw = core.action_to_velocity(empty_params, jnp.array(a, jnp.float32))
        assert float(gv) == pytest.approx(v, abs=1e-6)
        assert float(gw) == pytest.approx(w, abs=1e-6)
