"""The stages in MuJoCo (first part of the MuJoCo transfer check): the LiDAR through
``mj_multiRay`` equals morlnav's ray casts, movers follow the same loops, the idealised
robot follows the kinematic world's trajectory, and the real motors' speed limit shows.
Skipped, saying why, without the ``mujoco`` extra."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

from morlnav.sim import core
from morlnav.sim import geometry as geo
from morlnav.sim.params import make_params
from morlnav.sim.stage import load_stage

mujoco = pytest.importorskip("mujoco", reason="the MuJoCo engine needs the mujoco extra: pip install -e '.[mujoco]'")

from morlnav.physics.mujoco_world import MuJoCoWorld, RobotModel, build_mjcf, mover_positions  # noqa: E402


@pytest.mark.parametrize("stage", ["B", "A", "static", "crowd"])
def test_mujoco_lidar_equals_morlnav_ray_casts(stage):
    params = make_params(stage, lidar_noise=0.0)
    world = MuJoCoWorld(stage)
    rng = np.random.default_rng(0)
    half = params.arena_half_width - 0.3
    checked = on_movers = on_boxes = 0
    while checked < 20:
        pos = rng.uniform(-half, half, 2)
        heading, t = float(rng.uniform(-math.pi, math.pi)), float(rng.uniform(0.0, 30.0))
        phase = rng.uniform(0.0, 10.0, params.n_movers)
        movers = np.asarray(core.mover_positions(params, jnp.asarray(phase, jnp.float32), jnp.float32(t)))
        p32 = jnp.asarray(pos, jnp.float32)
        if min(float(core.static_clearance(params, p32)), float(core.mover_clearance(params, p32, movers))) < 0.2:
            continue  # inside or against an obstacle: not a pose the robot can have
        world.reset(pos, heading, phase=phase, time=t)
        np.testing.assert_allclose(world.movers(), movers, atol=1e-5)  # the same loops and phases
        want = np.asarray(core.lidar_ranges(None, params, p32, jnp.float32(heading), jnp.asarray(movers)))
        got = world.ranges(40)
        assert np.max(np.abs(got - want)) <= 1e-3  # 1 mm
        a = heading + np.arange(40) * (np.pi / 20)
        dirs = jnp.asarray(np.stack([np.cos(a), np.sin(a)], -1), jnp.float32)
        to_movers = np.asarray(geo.ray_circles(p32, dirs, jnp.asarray(movers), params.mover_radius))
        on_movers += int(np.sum(np.abs(to_movers - got) < 1e-3))
        on_boxes += int(np.sum(np.abs(np.asarray(geo.ray_boxes(p32, dirs, params.boxes)) - got) < 1e-3))
        checked += 1
    # beams that ended on a mover or on a box were among those compared
    assert on_movers > 0 or not params.n_movers
    assert on_boxes > 0 or not params.n_boxes


def test_the_model_builds_every_shipped_stage_with_its_obstacles():
    for name in ("empty", "static", "A", "B", "crowd"):
        stage = load_stage(name)
        model = mujoco.MjModel.from_xml_string(build_mjcf(stage))
        assert model.nmocap == len(stage.movers)
        boxes = sum(1 for i in range(model.ngeom) if (model.geom(i).name or "").startswith("box"))
        assert boxes == len(stage.static_boxes)


def _kinematic(commands, dt=0.1):
    params = make_params("empty", lidar_noise=0.0)
    state = core.state_at(params, (0.0, 0.0), 0.0, (2.0, 2.0))
    out = []
    for v, omega in commands:
        a = jnp.array([2 * v / params.v_max - 1, omega / params.w_max], jnp.float32)
        _, state, *_ = core.step(None, state, a, params)
        out.append((float(state.pos[0]), float(state.pos[1]), float(state.heading)))
    return np.asarray(out)


def _mujoco(commands, robot, dt=0.1):
    world = MuJoCoWorld("empty", robot)
    world.reset((0.0, 0.0), 0.0)
    out = []
    for v, omega in commands:
        world.drive(v, omega, dt)
        out.append(world.pose())
    return np.asarray(out)


# 6 s: straight at full speed, turning on the spot, an arc, slowing down
COMMANDS = [(0.22, 0.0)] * 20 + [(0.0, 1.0)] * 15 + [(0.15, -0.8)] * 15 + [(0.05, 0.3)] * 10
TOLERANCE_M = 0.012  # m, over 6 s and 1 m of driving (measured 0.009; docs/WORLD.md "MuJoCo")


def test_the_idealised_robot_follows_the_kinematic_trajectory():
    kin, mj = _kinematic(COMMANDS), _mujoco(COMMANDS, RobotModel.idealised())
    err = np.hypot(*(kin[:, :2] - mj[:, :2]).T)
    assert err.max() <= TOLERANCE_M, err.max()
    heading_err = np.abs((kin[:, 2] - mj[:, 2] + np.pi) % (2 * np.pi) - np.pi)
    assert heading_err.max() <= 0.05


def test_the_real_motors_cap_the_speed_at_the_no_load_speed():
    # 2 s at the full-speed command: the kinematic robot covers 0.22 * 2 = 0.44 m; the real
    # motors reach at most 61 rpm = 6.388 rad/s, 6.388 * 0.033 = 0.2108 m/s: under 0.4216 m.
    full = [(0.22, 0.0)] * 20
    kin, real = _kinematic(full), _mujoco(full, RobotModel())
    assert kin[-1, 0] == pytest.approx(0.44, abs=1e-5)
    assert real[-1, 0] <= 0.2108 * 2.0 + 1e-3
    assert kin[-1, 0] - real[-1, 0] >= 0.015  # measurably behind
    speed = (real[-1, 0] - real[-11, 0]) / 1.0  # the last second, at steady state
    assert speed == pytest.approx(RobotModel().no_load_speed * 0.033, abs=0.003)


def test_numpy_mover_positions_match_the_simulator():
    stage = load_stage("B")
    params = make_params("B")
    phase = np.linspace(0.0, 5.0, params.n_movers)
    for t in (0.0, 1.3, 17.7, 123.4):
        want = np.asarray(core.mover_positions(params, jnp.asarray(phase, jnp.float32), jnp.float32(t)))
        np.testing.assert_allclose(mover_positions(stage, phase, t), want, atol=1e-4)
