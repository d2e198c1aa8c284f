"""The Gymnasium and MO-Gymnasium faces: registration, env checker, kwargs, info, actions,
seeding, the vector reward, pickling and rendering."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import morlnav
from morlnav import MONavEnv, NavEnv, load_stage

INFO_KEYS = {"outcome", "is_success", "goal_distance", "goal_angle", "initial_goal_distance",
             "min_obstacle_dist", "linear_velocity", "angular_velocity", "reward_components"}
OUTCOMES = {"NONE", "SUCCESS", "COLLISION_WALL", "COLLISION_OBSTACLE", "TIMEOUT"}
# The reference project's five actions, normalised, and their (v m/s, omega rad/s).
DISCRETE = [((0.3, -1.0), (0.143, -2.0)), ((0.3, -0.5), (0.143, -1.0)), ((1.0, 0.0), (0.22, 0.0)),
            ((0.3, 0.5), (0.143, 1.0)), ((0.3, 1.0), (0.143, 2.0))]
MO_REWARD_WARNING = "must be a float"


@pytest.fixture(scope="module")
def env_b():
    return NavEnv("B")


@pytest.fixture(scope="module")
def env_b2():
    return NavEnv("B")


@pytest.fixture(scope="module")
def mo_env_b():
    return MONavEnv("B")


@pytest.fixture
def sdl_dummy(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")


def _quiet_spot(stage_name, candidates, horizon):
    """The candidate point farthest from every mover (phase 0) over [0, horizon] s,
    and that clearance."""
    stage = load_stage(stage_name)
    pts = np.asarray(candidates, np.float64)
    t = np.arange(0.0, horizon + 1e-9, 0.01)
    best = np.full(len(pts), np.inf)
    for mv in stage.movers:
        kf = np.asarray(mv.keyframes, np.float64)
        tau = np.mod(t, mv.period)
        xy = np.stack([np.interp(tau, kf[:, 0], kf[:, 1]), np.interp(tau, kf[:, 0], kf[:, 2])], axis=1)
        d = np.linalg.norm(pts[:, None, :] - xy[None], axis=-1).min(axis=1) - mv.radius
        best = np.minimum(best, d)
    i = int(np.argmax(best))
    return pts[i], float(best[i])


def _interior_spot(horizon):
    g = np.linspace(-1.5, 1.5, 31)
    return _quiet_spot("B", np.stack(np.meshgrid(g, g), -1).reshape(-1, 2), horizon)


def _near_wall_spot(horizon):
    ys = np.linspace(-1.9, 1.9, 39)
    return _quiet_spot("B", np.stack([np.full_like(ys, 1.95), ys], 1), horizon)


def _assert_info(info):
    assert set(info) == INFO_KEYS
    assert info["outcome"] in OUTCOMES
    assert isinstance(info["is_success"], bool)
    assert info["is_success"] == (info["outcome"] == "SUCCESS")
    for k in INFO_KEYS - {"outcome", "is_success", "reward_components"}:
        assert isinstance(info[k], float) and np.isfinite(info[k]), k
    rc = info["reward_components"]
    assert isinstance(rc, np.ndarray) and rc.dtype == np.float32 and rc.shape == (4,)


def _same_step(a, b):
    (oa, ra, ta, ua, ia), (ob, rb, tb, ub, ib) = a, b
    np.testing.assert_array_equal(oa, ob)
    np.testing.assert_array_equal(ra, rb)
    assert (ta, ua) == (tb, ub)
    assert ia.keys() == ib.keys()
    for k in ia:
        np.testing.assert_array_equal(ia[k], ib[k], err_msg=k)


# ----------------------------------------------------------------------------- registration


def test_env_ids_follow_the_naming():
    expected = set()
    for base in ("StageA", "StageB", "StageEmpty", "StageStatic", "StageCrowd"):
        for engine in ("", "MuJoCo-"):  # the kinematic world's ids, then MuJoCo's
            name = engine + base
            expected |= {f"morlnav/{name}-v0", f"morlnav/{name}-Discrete-v0", f"morlnav/MO-{name}-v0"}
    assert set(morlnav.ENV_IDS) == expected
    assert len(morlnav.ENV_IDS) == len(expected)
    for env_id in expected:
        assert env_id in gym.registry
    assert morlnav.register_envs() == morlnav.ENV_IDS  # idempotent


@pytest.mark.parametrize("env_id", morlnav.ENV_IDS)
def test_check_env(env_id, sdl_dummy):
    if "MuJoCo-" in env_id:
        pytest.importorskip("mujoco", reason="the MuJoCo ids need the mujoco extra: pip install -e '.[mujoco]'")
    env = gym.make(env_id)
    base = env.unwrapped
    assert base.spec is not None and base.spec.id == env_id
    assert isinstance(base, MONavEnv) == ("/MO-" in env_id)
    assert isinstance(base.action_space, gym.spaces.Discrete) == ("-Discrete-" in env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(base)
    messages = [str(w.message) for w in caught]
    if "/MO-" in env_id:
        assert all(MO_REWARD_WARNING in m for m in messages), messages
    else:
        assert messages == []
    env.close()


def test_kwargs_reach_the_env():
    env = gym.make("morlnav/StageB-v0", lidar_noise=0, dt=0.2, timeout=10, reward="reference")
    p = env.unwrapped.params
    assert (p.lidar_noise, p.dt, p.timeout_steps, p.reward_variant, p.stage_name) == (0.0, 0.2, 50, "reference", "B")
    assert env.unwrapped.metadata["render_fps"] == 5

    spot, clear = _interior_spot(12.0)
    assert clear > 0.5
    opts = {"start": spot, "goal": spot + np.array([1.2, 0.0]), "heading": 0.0, "mover_phase": np.zeros(6)}
    # no noise: the scan only depends on the state, not on the seed
    o1, _ = env.reset(seed=1, options=opts)
    o2, _ = env.reset(seed=2, options=opts)
    np.testing.assert_array_equal(o1, o2)
    spin = np.array([-1.0, 1.0], np.float32)  # v = 0, omega = 2: never reaches anything
    for i in range(1, 51):
        _, r, term, trunc, info = env.step(spin)
        assert not term
        assert trunc == (i == 50), i
        assert info["outcome"] == ("TIMEOUT" if i == 50 else "NONE")
        # reference variant: r_vlinear = -((0.22 - 0) * 10)**2 without the paper's factor 2
        assert info["reward_components"][2] == pytest.approx(-4.84 - 1.0, abs=1e-4)
    assert env.unwrapped.state_dict()["time"] == pytest.approx(10.0, abs=1e-4)


def test_default_noise_makes_scans_seed_dependent(env_b):
    spot, _ = _interior_spot(1.0)
    opts = {"start": spot, "goal": spot + np.array([1.2, 0.0]), "heading": 0.0, "mover_phase": np.zeros(6)}
    o1, _ = env_b.reset(seed=1, options=opts)
    o2, _ = env_b.reset(seed=2, options=opts)
    assert not np.array_equal(o1[:40], o2[:40])
    np.testing.assert_allclose(o1[:40], o2[:40], atol=0.1 / 3.5)
    np.testing.assert_array_equal(o1[40:], o2[40:])


# ----------------------------------------------------------------------------- info and actions


def test_info_keys_on_reset_and_every_step(env_b):
    rng = np.random.default_rng(0)
    obs, info = env_b.reset(seed=3)
    _assert_info(info)
    assert info["outcome"] == "NONE"
    assert obs.dtype == np.float32 and env_b.observation_space.contains(obs)
    ends = 0
    for _ in range(250):
        a = np.array([rng.uniform(0.3, 1.0), rng.uniform(-0.5, 0.5)], np.float32)
        obs, r, term, trunc, info = env_b.step(a)
        _assert_info(info)
        assert isinstance(r, float)
        assert env_b.observation_space.contains(obs)
        assert info["outcome"] != "NONE" or not (term or trunc)
        if term or trunc:
            ends += 1
            obs, info = env_b.reset()
            _assert_info(info)
    assert ends >= 1


def test_continuous_action_is_clipped(env_b):
    for wild, clipped in (([3.0, -7.0], [1.0, -1.0]), ([-5.0, 0.5], [-1.0, 0.5]), ([1e9, 1.5], [1.0, 1.0])):
        env_b.reset(seed=8)
        out_wild = env_b.step(np.array(wild, np.float32))
        env_b.reset(seed=8)
        out_clip = env_b.step(np.array(clipped, np.float32))
        _same_step(out_wild, out_clip)
        np.testing.assert_array_equal(out_wild[0][-2:], np.array(clipped, np.float32))
        assert out_wild[4]["linear_velocity"] == pytest.approx((clipped[0] + 1) / 2 * 0.22, abs=1e-6)
        assert out_wild[4]["angular_velocity"] == pytest.approx(clipped[1] * 2.0, abs=1e-6)


@pytest.mark.parametrize("bad,match", [
    (np.array([np.nan, 0.0], np.float32), "NaN"),
    (np.array([0.0, np.nan]), "NaN"),
    (np.zeros(3, np.float32), "shape"),
    (np.zeros((1, 2), np.float32), "shape"),
    (0.5, "shape"),
])
def test_bad_continuous_action_raises(env_b, bad, match):
    env_b.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env_b.step(bad)


def test_bad_discrete_action_raises():
    env = gym.make("morlnav/StageB-Discrete-v0")
    env.reset(seed=0)
    for bad in (5, -1, 1.5, np.float32(2.0), np.array([1]), True):
        with pytest.raises(ValueError, match=r"\[0, 5\)"):
            env.step(bad)
    env.step(np.int64(2))  # NumPy integers are fine (Discrete.sample returns them)


def test_discrete_actions_map_to_the_reference_actions(env_b):
    env_d = NavEnv("B", discrete=True)
    assert env_d.action_space == gym.spaces.Discrete(5)
    for i, (norm, (v, w)) in enumerate(DISCRETE):
        env_d.reset(seed=4)
        out_d = env_d.step(i)
        info = out_d[4]
        assert info["linear_velocity"] == pytest.approx(v, abs=1e-6)
        assert info["angular_velocity"] == pytest.approx(w, abs=1e-6)
        np.testing.assert_allclose(out_d[0][-2:], norm, atol=1e-7)
        # the same step as the continuous env given the normalised action
        env_b.reset(seed=4)
        _same_step(out_d, env_b.step(np.array(norm, np.float32)))


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        NavEnv("B").step(np.zeros(2, np.float32))


def test_unknown_reset_option_raises(env_b):
    with pytest.raises(ValueError, match="bogus") as exc:
        env_b.reset(seed=0, options={"bogus": 1})
    assert "allowed" in str(exc.value) and "start" in str(exc.value)
    with pytest.raises(ValueError, match="mover_phase"):
        env_b.reset(seed=0, options={"mover_phase": np.zeros(2)})


def test_reset_options_place_the_robot(env_b):
    obs, info = env_b.reset(seed=0, options={"start": (0.5, -0.5), "goal": (-0.5, 0.5), "heading": 0.25,
                                             "mover_phase": np.arange(6.0)})
    s = env_b.state_dict()
    np.testing.assert_allclose(s["pos"], [0.5, -0.5])
    np.testing.assert_allclose(s["goal"], [-0.5, 0.5])
    assert s["heading"] == pytest.approx(0.25)
    np.testing.assert_allclose(s["mover_phase"], np.arange(6.0))
    assert info["initial_goal_distance"] == pytest.approx(np.sqrt(2.0), abs=1e-6)
    assert info["goal_distance"] == pytest.approx(np.sqrt(2.0), abs=1e-6)
    assert obs[40] == pytest.approx(np.sqrt(2.0) / 5.94, abs=1e-6)


# ----------------------------------------------------------------------------- seeding


def _rollout(env, seed, n, action_seed=0):
    rng = np.random.default_rng(action_seed)
    out = [env.reset(seed=seed)]
    ends = 0
    for _ in range(n):
        a = np.array([rng.uniform(0.2, 1.0), rng.uniform(-0.6, 0.6)], np.float32)
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            ends += 1
            out.append(env.reset())
    return out, ends


def test_same_seed_same_trajectory_across_instances(env_b, env_b2):
    a, ends = _rollout(env_b, 42, 300)
    b, _ = _rollout(env_b2, 42, 300)
    assert ends >= 2  # reset() without a seed is exercised
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        if len(x) == 2:
            np.testing.assert_array_equal(x[0], y[0])
            for k in x[1]:
                np.testing.assert_array_equal(x[1][k], y[1][k])
        else:
            _same_step(x, y)
    c, _ = _rollout(env_b2, 43, 5)
    assert not np.array_equal(a[0][0], c[0][0])


def test_reset_seed_then_reset_continues_deterministically(env_b, env_b2):
    first_a, _ = env_b.reset(seed=11)
    second_a, _ = env_b.reset()
    third_a, _ = env_b.reset()
    first_b, _ = env_b2.reset(seed=11)
    second_b, _ = env_b2.reset()
    third_b, _ = env_b2.reset()
    np.testing.assert_array_equal(first_a, first_b)
    np.testing.assert_array_equal(second_a, second_b)
    np.testing.assert_array_equal(third_a, third_b)
    assert not np.array_equal(first_a, second_a) and not np.array_equal(second_a, third_a)
    again, _ = env_b.reset(seed=11)
    np.testing.assert_array_equal(again, first_a)


# ----------------------------------------------------------------------------- multi-objective


def _scripted_episodes():
    """Yield (options or None, action function) for: a success, a wall collision, random episodes."""
    inner, c_in = _interior_spot(10.0)
    wall, c_wall = _near_wall_spot(5.0)
    assert c_in > 0.5 and c_wall > 0.3
    phase = np.zeros(6)
    yield {"start": inner, "goal": inner + np.array([0.5, 0.0]), "heading": 0.0, "mover_phase": phase}, 40
    yield {"start": wall, "goal": np.array([0.0, 0.0]), "heading": 0.0, "mover_phase": phase}, 40
    yield None, 400


def _mo_and_scalar_run(mo_env, scalar_env, seed=21):
    rng = np.random.default_rng(seed)
    outcomes, records = [], []
    for i, (opts, max_steps) in enumerate(_scripted_episodes()):
        mo_env.reset(seed=seed + i, options=opts)
        scalar_env.reset(seed=seed + i, options=opts)
        for _ in range(max_steps):
            if opts is None:
                a = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
                a[0] = max(a[0], 0.2)
            else:
                a = np.array([1.0, 0.0], np.float32)
            mo = mo_env.step(a)
            sc = scalar_env.step(a)
            records.append((mo, sc))
            if mo[2] or mo[3]:
                outcomes.append(mo[4]["outcome"])
                if opts is not None:
                    break
                mo_env.reset()
                scalar_env.reset()
    return outcomes, records


def test_mo_reward_vector_and_its_sum(mo_env_b, env_b):
    outcomes, records = _mo_and_scalar_run(mo_env_b, env_b)
    assert outcomes[0] == "SUCCESS"
    assert outcomes[1] == "COLLISION_WALL"
    assert len(records) >= 300
    space = mo_env_b.reward_space
    assert space.shape == (4,) and space.dtype == np.float32
    assert mo_env_b.reward_dim == 4
    for (o, r, term, trunc, info), (so, sr, sterm, strunc, sinfo) in records:
        assert isinstance(r, np.ndarray) and r.dtype == np.float32 and r.shape == (4,)
        assert space.contains(r), r
        np.testing.assert_array_equal(r, info["reward_components"])
        np.testing.assert_array_equal(r, sinfo["reward_components"])
        assert float(r.astype(np.float64).sum()) == pytest.approx(sr, rel=1e-6, abs=1e-3)
        np.testing.assert_array_equal(o, so)
        assert (term, trunc) == (sterm, strunc)
    # the terminal bonuses are in the components they belong to
    success_r = next(r for (_, r, t, _, i), _ in records if i["outcome"] == "SUCCESS")
    assert success_r[0] > 2400
    crash_r = next(r for (_, r, t, _, i), _ in records if i["outcome"].startswith("COLLISION"))
    assert crash_r[1] <= -2000


def test_linear_reward_wrapper_gives_a_quarter_of_the_scalar(env_b):
    from mo_gymnasium.wrappers import LinearReward

    wrapped = LinearReward(gym.make("morlnav/MO-StageB-v0"), weight=np.full(4, 0.25))
    rng = np.random.default_rng(5)
    wrapped.reset(seed=9)
    env_b.reset(seed=9)
    ends = 0
    for _ in range(200):
        a = np.array([rng.uniform(0.3, 1.0), rng.uniform(-0.5, 0.5)], np.float32)
        _, r, term, trunc, info = wrapped.step(a)
        _, sr, sterm, strunc, _ = env_b.step(a)
        assert np.ndim(r) == 0
        assert float(r) == pytest.approx(sr / 4.0, rel=1e-6, abs=1e-3)
        assert info["vector_reward"].shape == (4,)
        assert (term, trunc) == (sterm, strunc)
        if term or trunc:
            ends += 1
            wrapped.reset()
            env_b.reset()
    assert ends >= 1


@pytest.mark.parametrize("via_make", [False, True])
def test_pickle_mid_episode_continues_identically(via_make):
    env = gym.make("morlnav/MO-StageB-v0") if via_make else MONavEnv("B")
    rng = np.random.default_rng(2)
    actions = [np.array([rng.uniform(0.0, 1.0), rng.uniform(-1, 1)], np.float32) for _ in range(40)]
    env.reset(seed=17)
    for a in actions[:15]:
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for a in actions[15:]:
        x, y = env.step(a), clone.step(a)
        _same_step(x, y)
        if x[2] or x[3]:
            (oa, ia), (ob, ib) = env.reset(), clone.reset()
            np.testing.assert_array_equal(oa, ob)
            assert ia.keys() == ib.keys()


def test_pickle_keeps_the_spec():
    env = gym.make("morlnav/MO-StageB-v0")
    clone = pickle.loads(pickle.dumps(env))
    assert clone.unwrapped.spec is not None and clone.unwrapped.spec.id == "morlnav/MO-StageB-v0"


# ----------------------------------------------------------------------------- rendering


def test_rgb_array_render():
    env = NavEnv("B", render_mode="rgb_array")
    env.reset(seed=6)
    frames = [env.render()]
    for _ in range(3):
        env.step(np.array([1.0, 0.3], np.float32))
        frames.append(env.render())
    for f in frames:
        assert isinstance(f, np.ndarray) and f.dtype == np.uint8 and f.shape == (480, 480, 3)
        assert f.std() > 0  # not a blank image
    for f0, f1 in zip(frames, frames[1:], strict=False):
        assert not np.array_equal(f0, f1)
    env.close()


def test_human_render_with_dummy_driver(sdl_dummy):
    import pygame

    env = NavEnv("B", render_mode="human")
    env.reset(seed=6)
    assert pygame.display.get_surface() is not None
    assert pygame.display.get_surface().get_size() == (480, 480)
    for _ in range(2):
        out = env.step(np.array([1.0, 0.0], np.float32))
        assert out[0].shape == (44,)
    assert env.render() is None
    env.close()
    assert not pygame.display.get_init()


def test_render_mode_is_validated():
    with pytest.raises(ValueError, match="render_mode"):
        NavEnv("B", render_mode="ansi")
