"""The robot runtime (morlnav.deploy.runtime) against hand-worked numbers: LaserScan conversion and
gap filling, the 44-value observation, the supervisor's stop rules, policy folder checks, and the
lockstep node core."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from morlnav.deploy import runtime as rt

STEP360 = 2 * math.pi / 360
STEP40 = 2 * math.pi / 40
CLEAR = [2.0] * 40  # a 40-beam scan with every obstacle 2 m away
GOAL = (2.0, 0.0)


def _scan(ranges, angle_min=0.0, inc=STEP40, **kw):
    return rt.convert_scan(ranges, angle_min, inc, 0.12, 3.5, **kw)


# ----------------------------------------------------------------------------- convert_scan


def test_360_beams_take_every_ninth_raw_beam():
    raw = 0.5 + 0.005 * np.arange(360)  # 0.5 .. 2.295 m: all valid
    s = _scan(raw, inc=STEP360)
    # beam k points at 9k degrees, raw beam i at i degrees -> raw index 9k
    assert s.beams == pytest.approx(raw[9 * np.arange(40)], abs=1e-12)
    assert s.valid_fraction == 1.0 and s.front_missing == 0.0
    assert s.nearest == pytest.approx(0.5)


def test_40_beams_are_the_identity():
    raw = 0.3 + 0.07 * np.arange(40)  # 0.3 .. 3.03 m
    assert _scan(raw).beams == pytest.approx(raw, abs=1e-12)


def test_247_beams_take_the_raw_beam_nearest_in_angle():
    inc = 2 * math.pi / 247  # raw beam i at i * 360/247 degrees
    raw = 0.5 + 0.01 * np.arange(247)
    s = _scan(raw, inc=inc)
    # beam k (9k degrees) sits at raw position 9k / (360/247) = 6.175 k; only k = 20 (123.5) is a tie
    # (7k = 20 mod 40), every other k is >= 0.025 spacing from one, so rounding is safe.
    ks = [k for k in range(40) if k != 20]
    expected = [round(k * 247 / 40) % 247 for k in ks]
    assert expected[:3] == [0, 6, 12] and expected[ks.index(3)] == 19  # 6.175 -> 6, 12.35 -> 12, 18.525 -> 19
    assert s.beams[ks] == pytest.approx(raw[expected], abs=1e-12)
    assert s.beams[20] in (raw[123], raw[124])


def test_rotated_angle_min_maps_by_angle():
    raw = 0.5 + 0.005 * np.arange(360)
    s = _scan(raw, angle_min=-math.pi, inc=STEP360)
    # raw index i points at -180 + i degrees: straight ahead is i = 180, 90 degrees is i = 270
    assert s.beams[0] == pytest.approx(raw[180], abs=1e-12)
    assert s.beams[10] == pytest.approx(raw[270], abs=1e-12)
    assert s.beams[20] == pytest.approx(raw[0], abs=1e-12)  # 180 degrees: raw 0 (-180) is the same direction


def test_missing_beams_are_filled_and_no_returns_read_max_range():
    raw = 1.0 + 0.01 * np.arange(40)  # raw[i] = 1.0 + 0.01 i
    raw[5] = np.nan  # neighbours 4 and 6 tie -> counter-clockwise 6: 1.06
    raw[10] = raw[11] = 0.0  # 10 -> 9 (distance 1): 1.09; 11 -> 12: 1.12
    raw[20] = 0.05  # below range_min 0.12: tie 19/21 -> 21: 1.21
    raw[30] = np.inf  # no return: 3.5
    raw[33] = 5.0  # above range_max 3.5: 3.5
    raw[36] = -np.inf  # missing: tie 35/37 -> 37: 1.37
    s = _scan(raw)
    want = 1.0 + 0.01 * np.arange(40)
    want[[5, 10, 11, 20, 30, 33, 36]] = [1.06, 1.09, 1.12, 1.21, 3.5, 3.5, 1.37]
    assert s.beams == pytest.approx(want, abs=1e-12)
    assert s.valid_fraction == pytest.approx(35 / 40)  # 5 missing; the two no-returns count as usable
    assert s.nearest == pytest.approx(1.0)


def test_all_nan_scan_reads_max_range_everywhere():
    s = _scan([math.nan] * 360, inc=STEP360)
    assert s.beams == pytest.approx(np.full(40, 3.5))
    assert s.valid_fraction == 0.0 and s.front_missing == 1.0 and s.nearest == math.inf


def test_range_offset_and_clipping():
    raw = np.full(40, 1.0)
    raw[1], raw[2], raw[3], raw[4] = 0.05, 3.48, np.inf, 0.10
    s = rt.convert_scan(raw, 0.0, STEP40, 0.0, 3.5, range_offset=0.05)
    # 1.0 + 0.05 = 1.05; 0.05 + 0.05 = 0.10 -> clipped up to 0.12; 3.48 + 0.05 = 3.53 -> 3.5; inf -> 3.5 (no offset);
    # 0.10 + 0.05 = 0.15
    assert s.beams[[0, 1, 2, 3, 4]] == pytest.approx([1.05, 0.12, 3.5, 3.5, 0.15], abs=1e-12)
    assert s.nearest == pytest.approx(0.10, abs=1e-12)  # the nearest valid range, offset included, unclipped


def test_sector_min_takes_the_minimum_within_half_a_beam():
    raw = 1.0 + 0.005 * np.arange(360)
    near4 = raw.copy()
    near4[4] = 0.3  # 4 degrees: within beam 0's +-4.5 degrees
    assert _scan(near4, inc=STEP360, mode="sector_min").beams[0] == pytest.approx(0.3)
    assert _scan(near4, inc=STEP360).beams[0] == pytest.approx(1.0)  # nearest: raw[0]
    near5 = raw.copy()
    near5[5] = 0.3  # 5 degrees: 4 from beam 1 (9 degrees), 5 from beam 0
    s = _scan(near5, inc=STEP360, mode="sector_min")
    # beam 0's sector is raw 356..359, 0..4: its minimum raw[0] = 1.0
    assert s.beams[0] == pytest.approx(1.0) and s.beams[1] == pytest.approx(0.3)
    assert _scan(near5, inc=STEP360).beams[1] == pytest.approx(raw[9])
    with pytest.raises(ValueError, match="mode"):
        _scan(raw, inc=STEP360, mode="mean")


def test_front_missing_counts_missing_raw_beams_within_30_degrees():
    raw = np.full(40, 1.0)
    # front +-30 degrees on a 9-degree grid: raw 0, 1, 2, 3 (27) and 37, 38, 39 -> 7 beams
    raw[0], raw[1], raw[39], raw[37] = np.nan, 0.0, np.nan, 0.05  # 4 missing (0.05 < range_min)
    raw[3] = np.inf  # a no-return is not missing
    raw[20] = np.nan  # behind: not in the front
    s = _scan(raw)
    assert s.front_missing == pytest.approx(4 / 7)
    assert s.valid_fraction == pytest.approx(35 / 40)


def test_fill_invalid_by_circular_index_distance():
    r = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    valid = np.array([True, False, False, True, False, False])
    # 1 -> 0 (d 1); 2 -> 3 (d 1); 4 -> 3 (d 1, beats 0 at d 2); 5 -> 0 (d 1 around the circle)
    assert rt.fill_invalid(r, valid, 9.0) == pytest.approx([1.0, 1.0, 4.0, 4.0, 4.0, 1.0])
    # ties: 1 sits between 0 and 2 -> counter-clockwise 2; 3 between 2 and 0 (around) -> 0 = 3 + 1 mod 4
    r4, v4 = np.array([1.0, 2.0, 3.0, 4.0]), np.array([True, False, True, False])
    assert rt.fill_invalid(r4, v4, 9.0) == pytest.approx([1.0, 3.0, 3.0, 1.0])
    # one valid beam across the circle (d = n/2 both ways) and none valid at all
    assert rt.fill_invalid(r4, np.array([False, False, True, False]), 9.0) == pytest.approx([3.0] * 4)
    assert rt.fill_invalid(r4, np.zeros(4, bool), 9.0) == pytest.approx([9.0] * 4)


# ----------------------------------------------------------------------------- observation


def test_observation_layout():
    beams = np.full(40, 1.75)
    beams[0], beams[1] = 7.0, -1.0  # 7 / 3.5 = 2 -> 1; negative -> 0
    meta = {"range_max": 3.5, "goal_distance_norm": 5.94}
    obs = rt.observation(meta, beams, 2.97, math.pi / 2, (0.2, -0.4))
    assert obs.shape == (44,) and obs.dtype == np.float32
    want = np.r_[[1.0, 0.0], np.full(38, 0.5), 0.5, 0.5, 0.2, -0.4]  # 1.75/3.5, 2.97/5.94, (pi/2)/pi
    assert obs == pytest.approx(want, abs=1e-6)
    assert rt.observation(meta, beams, 10.0, -math.pi, (0, 0))[40:42] == pytest.approx([1.0, -1.0])


def test_goal_polar_and_yaw():
    # robot at (1, 1) facing +y; the goal at (0, 1) is 1 m to its left
    assert rt.goal_polar(1.0, 1.0, math.pi / 2, 0.0, 1.0) == pytest.approx((1.0, math.pi / 2))
    # facing -3 rad, the goal at (-1, 0) lies at pi in the world: pi + 3 wraps to 3 - pi
    assert rt.goal_polar(0.0, 0.0, -3.0, -1.0, 0.0) == pytest.approx((1.0, 3.0 - math.pi))
    assert rt.yaw_of(0.0, 0.0, math.sin(0.5), math.cos(0.5)) == pytest.approx(1.0)
    assert rt.yaw_of(0.0, 0.0, 0.0, 1.0) == 0.0


# ----------------------------------------------------------------------------- policy folders and supervisor


def _meta():
    return {"format": 1, "network": {"layers": [{"w": "layer0_w", "b": "layer0_b"}], "output": "tanh"},
            "observation": {"size": 44, "beams": 40, "range_min": 0.12, "range_max": 3.5, "goal_distance_norm": 5.94},
            "actions": {"kind": "continuous", "v_max": 0.22, "w_max": 2.0}, "preference": {"dim": 0},
            "robot": {"collision_distance": 0.13, "goal_tolerance": 0.2, "control_period": 0.1, "timeout": 50.0}}


def _folder(tmp_path, meta=None, n_in=44):
    # one linear layer, zero weights, bias (10, 0): tanh -> a = (1, 0) -> v = (1 + 1) / 2 * 0.22 = 0.22, omega = 0
    (tmp_path / "policy.json").write_text(json.dumps(meta or _meta()))
    np.savez(tmp_path / "policy.npz", layer0_w=np.zeros((n_in, 2), np.float32),
             layer0_b=np.array([10.0, 0.0], np.float32))
    return str(tmp_path)


@pytest.fixture
def ctl(tmp_path):
    c = rt.Controller(rt.load(_folder(tmp_path)))
    assert c.set_goal(*GOAL, "odom", 0.0) is None
    return c


def _feed(c, t, x=0.0, ranges=CLEAR, scan_t=None, odom_t=None):
    c.set_scan(ranges, 0.0, STEP40, 0.12, 3.5, t if scan_t is None else scan_t)
    c.set_odom(x, 0.0, 0.0, t if odom_t is None else odom_t)
    return c.tick(t)


def _stopped(cmd, reason):
    assert (cmd.v, cmd.omega, cmd.reason) == (0.0, 0.0, reason)


def test_controller_drives_within_bounds(ctl):
    cmd = _feed(ctl, 1.0)
    assert cmd.reason is None and 0.0 <= cmd.v <= 0.22 and abs(cmd.omega) <= 2.0
    assert (cmd.v, cmd.omega) == pytest.approx((0.22, 0.0), abs=1e-6)
    assert ctl.prev_action == pytest.approx((1.0, 0.0), abs=1e-6)


def test_no_goal_and_refused_goal(tmp_path):
    c = rt.Controller(rt.load(_folder(tmp_path)))
    _stopped(_feed(c, 1.0), "no_goal")
    err = c.set_goal(*GOAL, "map", 1.0)
    assert err is not None and "'map'" in err and c.goal is None
    _stopped(_feed(c, 1.1), "no_goal")


def test_estop(ctl):
    ctl.estop = True
    _stopped(_feed(ctl, 1.0), "estop")
    ctl.estop = False
    assert _feed(ctl, 1.1).reason is None  # waits, does not end the episode


def test_stale_scan_and_odom(ctl):
    assert _feed(ctl, 1.5, scan_t=1.0).reason is None  # exactly 0.5 s old: not yet stale
    _stopped(_feed(ctl, 1.6, scan_t=1.0), "stale_scan")  # 0.6 s > 0.5 s
    _stopped(_feed(ctl, 1.6, odom_t=1.0), "stale_odom")
    assert ctl.ended is None


def test_blocked_ends_the_episode(ctl):
    ranges = list(CLEAR)
    ranges[20] = 0.19  # behind, 0.19 >= 0.13 + 0.05
    assert _feed(ctl, 1.0, ranges=ranges).reason is None
    ranges[20] = 0.17  # < 0.18
    cmd = _feed(ctl, 1.1, ranges=ranges)
    _stopped(cmd, "blocked")
    assert cmd.outcome == "blocked" and ctl.episodes == [("blocked", pytest.approx(1.1))]
    _stopped(_feed(ctl, 1.2), "blocked")  # a clear scan: still standing until a new goal
    ctl.set_goal(*GOAL, "odom", 1.3)
    assert _feed(ctl, 1.3).reason is None


def test_front_blind_waits(ctl):
    ranges = list(CLEAR)
    for i in (0, 1, 2, 38, 39):  # 5 of the 7 front beams missing: 0.71 > 0.5
        ranges[i] = math.nan
    _stopped(_feed(ctl, 1.0, ranges=ranges), "front_blind")
    ranges[38] = ranges[39] = 2.0  # 3 of 7: 0.43
    assert _feed(ctl, 1.1, ranges=ranges).reason is None


def test_no_valid_beam(ctl):
    cmd = _feed(ctl, 1.0, ranges=[math.nan] * 40)
    _stopped(cmd, "no_valid_beam")
    assert cmd.outcome is None and ctl.ended is None


def test_success_within_goal_tolerance(ctl):
    assert _feed(ctl, 1.0, x=1.75).reason is None  # 0.25 m from the goal
    cmd = _feed(ctl, 1.1, x=1.85)  # 0.15 m < 0.20
    _stopped(cmd, "success")
    assert cmd.outcome == "success" and ctl.episodes == [("success", pytest.approx(1.1))]


def test_timeout_after_the_goal(ctl):
    assert _feed(ctl, 49.9).reason is None
    cmd = _feed(ctl, 50.0)  # 50 s after the goal at t = 0
    _stopped(cmd, "timeout")
    assert cmd.outcome == "timeout"


def test_from_folder_takes_the_robot_section(tmp_path):
    meta = _meta()
    meta["robot"].update(timeout=7.0, goal_tolerance=0.3)
    c = rt.Controller.from_folder(_folder(tmp_path, meta))
    c.set_goal(*GOAL, "odom", 0.0)
    assert _feed(c, 6.9, x=1.65).reason is None  # 0.35 m from the goal: beyond 0.3
    assert _feed(c, 6.95, x=1.75).reason == "success"  # 0.25 m: under 0.3 (the default 0.2 would drive on)
    c.set_goal(*GOAL, "odom", 0.0)
    assert _feed(c, 7.0).reason == "timeout"


def test_clamp_and_shutdown(tmp_path):
    sup = rt.Supervisor()
    assert sup.clamp(math.nan, math.nan) == (0.0, 0.0)
    assert sup.clamp(0.5, 5.0) == (0.22, 2.0)
    assert sup.clamp(-0.1, -5.0) == (0.0, -2.0)
    assert sup.clamp(0.1, -0.5) == (0.1, -0.5)
    c = rt.Controller(rt.load(_folder(tmp_path)), rt.SupervisorSettings(shutdown_zeros=3))
    cmds = c.shutdown_commands()
    assert [(x.v, x.omega, x.reason) for x in cmds] == [(0.0, 0.0, "shutdown")] * 3


# ----------------------------------------------------------------------------- bad policy folders


def test_missing_policy_json(tmp_path):
    with pytest.raises(rt.PolicyFormatError, match="policy.json is missing"):
        rt.read_meta(str(tmp_path))


def test_wrong_format(tmp_path):
    meta = _meta()
    meta["format"] = 2
    with pytest.raises(rt.PolicyFormatError, match="format 2"):
        rt.load(_folder(tmp_path, meta))


def test_missing_field(tmp_path):
    meta = _meta()
    del meta["robot"]["timeout"]
    with pytest.raises(rt.PolicyFormatError, match="'robot.timeout'"):
        rt.read_meta(_folder(tmp_path, meta))


def test_network_input_size_must_match(tmp_path):
    # 45 inputs; observation.size 44 + preference.dim 0 = 44
    with pytest.raises(rt.PolicyFormatError, match="takes 45 inputs"):
        rt.load(_folder(tmp_path, n_in=45))


# ----------------------------------------------------------------------------- NodeCore in lockstep


def _node(tmp_path):
    sent, logs = [], []
    c = rt.Controller(rt.load(_folder(tmp_path)))
    node = rt.NodeCore(c, lockstep=True, publish=lambda cmd, stamp: sent.append((cmd, stamp)),
                       log=lambda level, text: logs.append((level, text)))
    return node, sent, logs


def _pair(node, stamp):
    node.on_scan(CLEAR, 0.0, STEP40, 0.12, 3.5, stamp, 0.0)
    node.on_odom(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, stamp, 0.0)


def test_lockstep_one_command_per_pair(tmp_path):
    node, sent, _ = _node(tmp_path)
    node.on_goal(*GOAL, "odom", 1_000_000_000, 0.0)
    _pair(node, 2_000_000_000)
    assert len(sent) == 1 and sent[0][1] == 2_000_000_000
    assert sent[0][0].reason is None and sent[0][0].v == pytest.approx(0.22, abs=1e-6)
    node.on_scan(CLEAR, 0.0, STEP40, 0.12, 3.5, 2_000_000_000, 0.0)  # the pair asked again
    assert len(sent) == 2 and sent[1][0] is sent[0][0] and sent[1][1] == 2_000_000_000  # same command, no tick
    # 60 s > goal (1 s) + timeout (50 s): the next episode's pair waits for its goal
    _pair(node, 60_000_000_000)
    assert len(sent) == 2
    node.on_goal(*GOAL, "odom", 60_000_000_000, 0.0)
    assert len(sent) == 3 and sent[2][1] == 60_000_000_000 and sent[2][0].reason is None


def test_lockstep_pair_before_its_goal_waits(tmp_path):
    node, sent, _ = _node(tmp_path)
    node.on_goal(*GOAL, "odom", 5_000_000_000, 0.0)
    _pair(node, 4_000_000_000)  # older than the goal
    assert sent == []


def test_callback_errors_stop_the_robot(tmp_path):
    node, sent, logs = _node(tmp_path)
    node.on_scan("not ranges", 0.0, STEP40, 0.12, 3.5, 1, 0.0)  # must not raise
    assert len(sent) == 1
    cmd, stamp = sent[0]
    assert (cmd.v, cmd.omega, cmd.reason, stamp) == (0.0, 0.0, "error", None)
    assert logs[-1][0] == "error" and "on_scan failed" in logs[-1][1]
    node.on_odom(0.0, 0.0, None, 0.0, 0.0, 1.0, 1, 0.0)  # a None quaternion component
    assert sent[-1][0].reason == "error" and len(sent) == 2


def test_a_goal_in_another_frame_is_refused_and_logged_and_nothing_drives(tmp_path):
    node, sent, logs = _node(tmp_path)
    node.on_goal(*GOAL, "map", 1_000_000_000, 0.0)
    assert logs[-1][0] == "error" and "'map'" in logs[-1][1] and "'odom'" in logs[-1][1]
    _pair(node, 2_000_000_000)
    assert sent == []  # no goal accepted: lockstep answers nothing yet
    timer = rt.NodeCore(node.ctl, lockstep=False, publish=lambda cmd, stamp: sent.append(cmd), log=lambda *a: None)
    timer.on_timer(0.0)
    assert (sent[-1].v, sent[-1].omega, sent[-1].reason) == (0.0, 0.0, "no_goal")


def test_message_forms_read_ros_fields(tmp_path):
    from types import SimpleNamespace as NS

    node, sent, _ = _node(tmp_path)
    node.now, node.stamp_ns = (lambda: 0.0), (lambda stamp: stamp.ns)  # what the adapters give
    goal = NS(header=NS(frame_id="odom", stamp=NS(ns=1_000_000_000)), pose=NS(position=NS(x=GOAL[0], y=GOAL[1])))
    node.on_goal_msg(goal)
    stamp = NS(ns=2_000_000_000)
    scan = NS(header=NS(stamp=stamp), ranges=CLEAR, angle_min=0.0, angle_increment=STEP40, range_min=0.12,
              range_max=3.5)
    odom = NS(header=NS(stamp=stamp),
              pose=NS(pose=NS(position=NS(x=0.0, y=0.0), orientation=NS(x=0.0, y=0.0, z=0.0, w=1.0))))
    node.on_scan_msg(scan)
    node.on_odom_msg(odom)
    assert len(sent) == 1 and sent[0][0].reason is None and node.ctl.goal == GOAL
