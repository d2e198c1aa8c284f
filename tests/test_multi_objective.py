"""Multi-objective learning: targets, preferences, Pareto metrics, training logs, CLI.

Expected numbers are literals worked by hand in the comments beside them.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

from morlnav.agents import MultiObjectiveSettings, envelope_dqn, make_agent, mo_td3, with_preference
from morlnav.agents.envelope_dqn import EnvelopeSettings
from morlnav.agents.mo_ddpg import td_target as mo_ddpg_target
from morlnav.agents.mo_td3 import MOTD3Settings
from morlnav.agents.preferences import (
    NAMED_PREFERENCES,
    PreferenceError,
    check_weights,
    parse_weights,
    relabel,
    safety_sweep,
    sample_weights,
    scalarise,
    weight_grid,
)
from morlnav.agents.replay import Batch
from morlnav.api import train
from morlnav.cli.main import app
from morlnav.evaluate import pareto
from morlnav.evaluate.run import evaluate_front_run, evaluate_run
from morlnav.files import write_csv
from morlnav.report.pareto_figures import read_pareto_log
from morlnav.runs import WEIGHT_COLUMNS, load_pooled_policy, rundir
from morlnav.runs.config import ConfigError, build_config
from morlnav.runs.machine import MACHINE_COLUMNS, describe_machine, read_machines, this_machine
from morlnav.sim.core import OBS_SIZE

cli = CliRunner()
CFG = MOTD3Settings(gamma=0.9)


# ----------------------------------------------------------------------------- MO-TD3 target


def test_mo_td3_target_takes_the_whole_vector_of_the_pessimistic_twin():
    w = jnp.array([[0.5, 0.5, 0.0, 0.0]])
    q1 = jnp.array([[10.0, 0.0, 0.0, 0.0]])  # w.q1 = 5
    q2 = jnp.array([[4.0, 4.0, 0.0, 0.0]])  # w.q2 = 4 -> the pessimistic twin
    r = jnp.array([[1.0, 1.0, 1.0, 1.0]])
    y = mo_td3.td_target(CFG, w, q1, q2, r, jnp.array([0.0]))
    # r + 0.9 * (4, 4, 0, 0) = (4.6, 4.6, 1, 1); the elementwise minimum (4, 0, 0, 0) would give (4.6, 1, 1, 1).
    np.testing.assert_allclose(np.asarray(y), [[4.6, 4.6, 1.0, 1.0]], rtol=1e-6)
    # A terminal transition: just r.
    np.testing.assert_allclose(np.asarray(mo_td3.td_target(CFG, w, q1, q2, r, jnp.array([1.0]))), r)


def test_mo_td3_twin_choice_uses_the_preference_and_the_component_scale():
    q1 = jnp.array([10.0, 0.0, 0.0, 0.0])
    q2 = jnp.array([4.0, 8.0, 0.0, 0.0])
    w = jnp.array([0.5, 0.5, 0.0, 0.0])
    # Unscaled: w.q1 = 5, w.q2 = 6 -> q1.
    np.testing.assert_array_equal(np.asarray(mo_td3.pessimistic_twin(w, q1, q2, (1.0, 1.0, 1.0, 1.0))), q1)
    # Safety learned x10: raw values q / c, w.q1 = 5, w.q2 = 0.5*4 + 0.5*0.8 = 2.4 -> q2.
    np.testing.assert_array_equal(np.asarray(mo_td3.pessimistic_twin(w, q1, q2, (1.0, 10.0, 1.0, 1.0))), q2)
    # Another preference picks the other twin: w = (0, 1, 0, 0): 0 < 8 -> q1.
    np.testing.assert_array_equal(
        np.asarray(mo_td3.pessimistic_twin(jnp.array([0.0, 1.0, 0.0, 0.0]), q1, q2, (1.0,) * 4)), q1)


def test_mo_ddpg_vector_target():
    y = mo_ddpg_target(CFG, jnp.array([[2.0, -1.0, 0.0, 10.0]]), jnp.array([[1.0, 0.0, -1.0, 0.0]]), jnp.array([0.0]))
    # (1, 0, -1, 0) + 0.9 * (2, -1, 0, 10) = (2.8, -0.9, -1, 9)
    np.testing.assert_allclose(np.asarray(y), [[2.8, -0.9, -1.0, 9.0]], rtol=1e-6)


# ----------------------------------------------------------------------------- envelope target


ENV_W = jnp.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
# Q'(s', a, w_j) for j = 0, 1 and two actions (vectors over goal, safety, speed, smoothness).
ENV_Q = jnp.array([
    [[3.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]],  # under w_0
    [[0.0, 2.0, 0.0, 0.0], [5.0, -1.0, 0.0, 0.0]],  # under w_1
])


def test_envelope_target_maximises_over_actions_and_preferences():
    cfg = EnvelopeSettings(gamma=0.5)
    r = jnp.array([1.0, 0.0, 0.0, 0.0])
    y = envelope_dqn.envelope_target(cfg, ENV_W, ENV_Q, ENV_Q, r, jnp.float32(0.0))
    # Copy 0, w = (1, 0, 0, 0): scores 3, 1, 0, 5 -> (w_1, action 1) = (5, -1, 0, 0), not its own best (3, 0, 0, 0);
    #   y = (1, 0, 0, 0) + 0.5 (5, -1, 0, 0) = (3.5, -0.5, 0, 0).
    # Copy 1, w = (0, 1, 0, 0): scores 0, 1, 2, -1 -> (w_1, action 0) = (0, 2, 0, 0); y = (1, 1, 0, 0).
    np.testing.assert_allclose(np.asarray(y), [[3.5, -0.5, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]])
    # Terminal: r for both copies.
    np.testing.assert_allclose(np.asarray(envelope_dqn.envelope_target(cfg, ENV_W, ENV_Q, ENV_Q, r, 1.0)),
                               [[1.0, 0.0, 0.0, 0.0]] * 2)


def test_envelope_target_double_selects_with_one_network_and_evaluates_with_the_other():
    cfg = EnvelopeSettings(gamma=1.0)
    select = ENV_Q.at[0, 0, 0].set(9.0)  # the selecting network prefers (w_0, action 0) for copy 0
    y = envelope_dqn.envelope_target(cfg, ENV_W, ENV_Q, select, jnp.zeros(4), 0.0)
    # Copy 0 evaluates the chosen (w_0, action 0) with the evaluating network: (3, 0, 0, 0).
    np.testing.assert_allclose(np.asarray(y[0]), [3.0, 0.0, 0.0, 0.0])


def test_homotopy_lambda_goes_linearly_from_zero_to_one():
    cfg = EnvelopeSettings(homotopy_steps=100)
    got = [float(envelope_dqn.homotopy_lambda(cfg, u)) for u in (0, 25, 100, 1000)]
    assert got == [0.0, 0.25, 1.0, 1.0]
    half = EnvelopeSettings(homotopy_steps=100, homotopy_final=0.5)
    assert [float(envelope_dqn.homotopy_lambda(half, u)) for u in (0, 50, 100, 1000)] == [0.0, 0.25, 0.5, 0.5]
    off = EnvelopeSettings(homotopy_steps=100, homotopy_final=0.0)
    assert [float(envelope_dqn.homotopy_lambda(off, u)) for u in (0, 50, 1000)] == [0.0, 0.0, 0.0]
    with pytest.raises(ConfigError, match="agent.homotopy_final"):
        build_config("envelope-dqn", "empty", settings={"agent.homotopy_final": 1.5})


# ----------------------------------------------------------------------------- preferences


def test_weight_grid_is_the_simplex_lattice():
    for n, count in ((1, 4), (2, 10), (3, 20), (4, 35)):
        g = weight_grid(n)
        assert g.shape == (count, 4)  # C(n + 3, 3)
        np.testing.assert_allclose(g.sum(axis=1), 1.0, rtol=1e-6)
        assert np.all(g >= 0)
        np.testing.assert_allclose(g * n, np.round(g * n), atol=1e-5)  # multiples of 1/n
        assert len({tuple(np.round(row * n).astype(int)) for row in g}) == count  # all distinct
    np.testing.assert_array_equal(weight_grid(1), np.eye(4, dtype=np.float32))
    with pytest.raises(PreferenceError, match="partitions"):
        weight_grid(0)


def test_safety_sweep_spreads_the_rest_equally():
    s = safety_sweep(3)
    np.testing.assert_allclose(s, [[1 / 3, 0.0, 1 / 3, 1 / 3], [1 / 6, 0.5, 1 / 6, 1 / 6], [0.0, 1.0, 0.0, 0.0]],
                               rtol=1e-6)


def test_sampled_weights_cover_the_simplex():
    w = np.asarray(sample_weights(jax.random.PRNGKey(0), (4000,)))
    assert w.shape == (4000, 4)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=1e-5)
    assert np.all(w >= 0)
    np.testing.assert_allclose(w.mean(axis=0), 0.25, atol=0.015)  # Dirichlet(1): mean 1/4 each
    assert w.max() > 0.9 and np.mean(w.max(axis=1) > 0.6) > 0.05  # reaches near the corners


@pytest.mark.parametrize("alpha, variance", [(0.25, 3 / 32), (1.0, 3 / 80), (4.0, 3 / 272)])
def test_preference_alpha_moves_the_draws_to_the_corners_or_the_centre(alpha, variance):
    """Dirichlet(a, a, a, a): each weight is Beta(a, 3a), variance 3a^2 / ((4a)^2 (4a + 1)) =
    3 / (16 (4a + 1)): 3/32 at a = 1/4 (the draws crowd the corners and edges), 3/80 at 1."""
    w = np.asarray(sample_weights(jax.random.PRNGKey(3), (20000,), alpha))
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=1e-5)
    np.testing.assert_allclose(w.mean(axis=0), 0.25, atol=0.01)
    np.testing.assert_allclose(w.var(axis=0), variance, rtol=0.06)


@pytest.mark.parametrize("algo", ["mo-td3", "mo-ddpg", "envelope-dqn"])
def test_every_multi_objective_agent_draws_its_preferences_with_preference_alpha(algo):
    key = jax.random.PRNGKey(5)
    cfg = build_config(algo, "empty", settings={"agent.preference_alpha": 0.25, "agent.hidden": [8, 8]})
    agent = make_agent(algo, cfg.agent)
    state = agent.episode_start(agent.init(jax.random.PRNGKey(0)), key)
    np.testing.assert_array_equal(np.asarray(agent.preference(state)), np.asarray(sample_weights(key, (), 0.25)))
    default = make_agent(algo, build_config(algo, "empty", settings={"agent.hidden": [8, 8]}).agent)
    state = default.episode_start(default.init(jax.random.PRNGKey(0)), key)  # 1 by default: today's draws
    np.testing.assert_array_equal(np.asarray(default.preference(state)),
                                  np.asarray(jax.random.dirichlet(key, jnp.ones(4, jnp.float32))))
    with pytest.raises(ConfigError, match="agent.preference_alpha"):
        build_config(algo, "empty", settings={"agent.preference_alpha": 0})


def test_relabel_repeats_each_transition_with_its_own_weights():
    batch = Batch(jnp.arange(3.0)[:, None], jnp.zeros((3, 2)), jnp.zeros((3, 4)), jnp.zeros((3, 1)), jnp.zeros(3))
    rep, w = relabel(jax.random.PRNGKey(1), batch, 2)
    np.testing.assert_array_equal(np.asarray(rep.obs[:, 0]), [0, 0, 1, 1, 2, 2])
    assert w.shape == (6, 4) and not np.allclose(w[0], w[1])
    _, corners = relabel(jax.random.PRNGKey(1), batch, 2, 0.25)  # the draws of sample_weights with its alpha
    np.testing.assert_array_equal(np.asarray(corners), np.asarray(sample_weights(jax.random.PRNGKey(1), (6,), 0.25)))


def test_scalarise_undoes_the_component_scale():
    # w = (0.5, 0.5, 0, 0), q = (2, 30) learned with safety x10: 0.5*2 + 0.5*3 = 2.5
    assert float(scalarise(jnp.array([0.5, 0.5, 0, 0]), jnp.array([2.0, 30.0, 7, 7]), (1.0, 10.0, 1.0, 1.0))) == 2.5


def test_weights_are_checked_and_normalised():
    np.testing.assert_allclose(check_weights([2, 2, 4, 0]), [0.25, 0.25, 0.5, 0.0])
    np.testing.assert_allclose(parse_weights("0.1,0.6,0.2,0.1"), [0.1, 0.6, 0.2, 0.1], rtol=1e-6)
    np.testing.assert_allclose(parse_weights("1,1,1,1"), [0.25] * 4)
    np.testing.assert_allclose(parse_weights("Safety"), NAMED_PREFERENCES["safety"])
    for text, needle in (("0.5,0.5", "4 numbers"), ("0.2,0.2,0.2,0.2,0.2", "4 numbers"),
                         ("-0.1,0.5,0.3,0.3", ">= 0"), ("nan,0.5,0.3,0.2", "finite"),
                         ("0,0,0,0", "not all be zero"), ("a,b,c,d", "comma-separated")):
        with pytest.raises(PreferenceError, match=needle) as err:
            parse_weights(text)
        assert "\n" not in str(err.value)


# ----------------------------------------------------------------------------- Pareto metrics


FRONT_2D = np.array([[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [1.0, 1.0], [2.0, 2.0]])


def test_pareto_filter_keeps_the_nondominated_and_one_of_each_duplicate():
    np.testing.assert_array_equal(pareto.pareto_mask(FRONT_2D), [True, True, True, False, False])
    assert pareto.cardinality(FRONT_2D) == 3


def test_hypervolume_of_small_fronts():
    # [0,1]x[0,3] u [0,2]x[0,2] u [0,3]x[0,1] = 3 + (4 - 2) + (3 - 2) = 6
    assert pareto.hypervolume(FRONT_2D) == pytest.approx(6.0)
    # From (1, 1) only (2, 2) has volume: (1, 3) and (3, 1) give boxes of zero width / height -> 1 x 1
    assert pareto.hypervolume(FRONT_2D, reference=[1.0, 1.0]) == pytest.approx(1.0)
    assert pareto.hypervolume([[0.5, 0.5, 0.5, 0.5]]) == pytest.approx(0.0625)
    # 1*1*1*0.5 + 0.5^3*1 - overlap 0.5^3*0.5 = 0.5 + 0.125 - 0.0625
    assert pareto.hypervolume([[1, 1, 1, 0.5], [0.5, 0.5, 0.5, 1]]) == pytest.approx(0.5625)


def test_expected_utility_is_the_mean_of_the_best_utility_per_preference():
    weights = [[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]]
    # best w.p: 3 (point (3, 1)), 3 (point (1, 3)), 2 (any of the three) -> mean 8/3
    assert pareto.expected_utility(FRONT_2D, weights) == pytest.approx(8 / 3)


def test_normalisation_maps_reference_to_zero_and_ideal_to_one():
    mid = (pareto.REFERENCE_POINT + pareto.IDEAL_POINT) / 2
    got = pareto.normalise([pareto.REFERENCE_POINT, pareto.IDEAL_POINT, mid, pareto.REFERENCE_POINT - 1000])
    np.testing.assert_allclose(got, [[0] * 4, [1] * 4, [0.5] * 4, [0] * 4])
    # A point at the reference adds no volume; the ideal point fills the box.
    assert pareto.front_metrics([pareto.IDEAL_POINT], np.eye(4))["hypervolume"] == pytest.approx(1.0)
    assert pareto.front_metrics([pareto.REFERENCE_POINT], np.eye(4))["hypervolume"] == 0.0


def test_dominance_margin():
    span = pareto.IDEAL_POINT - pareto.REFERENCE_POINT
    q = np.array([0.0, -100.0, -100.0, -100.0])
    better = q + 0.1 * span  # 0.1 above in every objective
    mixed = q + np.array([0.3, -0.05, 0.3, 0.3]) * span  # worse in safety by 0.05
    assert pareto.dominance_margin([mixed, better], q) == pytest.approx(0.1)
    assert pareto.dominance_margin([mixed], q) == pytest.approx(-0.05)
    assert pareto.dominance_margin([q], q) == 0.0  # meeting counts


# ----------------------------------------------------------------------------- agents


@pytest.mark.parametrize("algo", ["mo-td3", "mo-ddpg", "envelope-dqn"])
def test_mo_agents_update_and_condition_on_the_preference(algo):
    cfg = MultiObjectiveSettings(hidden=(16, 16), batch_size=4, relabel_weights=3)
    agent = make_agent(algo, cfg)
    assert agent.objectives == 4
    state = agent.init(jax.random.PRNGKey(0))
    w0 = np.asarray(agent.preference(state))
    assert w0.shape == (4,) and abs(w0.sum() - 1) < 1e-5
    w1 = np.asarray(agent.preference(agent.episode_start(state, jax.random.PRNGKey(5))))
    assert not np.allclose(w0, w1)  # a new preference per episode
    k = jax.random.split(jax.random.PRNGKey(2), 5)
    act_dim = 1 if agent.discrete else 2
    action = (jax.random.randint(k[0], (4, 1), 0, 5).astype(jnp.float32) if agent.discrete
              else jax.random.uniform(k[0], (4, 2), minval=-1, maxval=1))
    batch = Batch(jax.random.normal(k[1], (4, OBS_SIZE)), action, 100 * jax.random.normal(k[2], (4, 4)),
                  jax.random.normal(k[3], (4, OBS_SIZE)), jnp.array([0.0, 1.0, 0.0, 0.0]))
    assert batch.action.shape[1] == act_dim
    new, metrics = jax.jit(agent.update)(state, batch, k[4])
    assert np.isfinite(float(metrics["critic_loss"]))
    changed = [not np.array_equal(a, b) for a, b in zip(jax.tree.leaves(new), jax.tree.leaves(state), strict=True)]
    assert any(changed)
    # One network, many policies: the greedy action over a batch of observations depends on w.
    obs = jax.random.uniform(k[1], (64, OBS_SIZE))
    pp = agent.policy_params(new)
    a_goal = np.asarray(agent.greedy({**pp, "w": jnp.array([1.0, 0, 0, 0])}, obs))
    a_safe = np.asarray(agent.greedy({**pp, "w": jnp.array([0, 1.0, 0, 0])}, obs))
    assert a_goal.shape == (64, 2) and not np.array_equal(a_goal, a_safe)


def test_with_preference_sets_every_seed():
    pp = {"net": [{"w": jnp.zeros((3, 2, 2))}], "w": jnp.zeros((3, 4))}
    out = with_preference(pp, [0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(np.asarray(out["w"]), [[0.1, 0.2, 0.3, 0.4]] * 3)


def test_config_inherits_the_base_algorithm_and_checks_mo_settings():
    cfg = build_config("mo-td3", "B", preset="tuned")
    td3 = build_config("td3", "B", preset="tuned")
    assert cfg.agent.critic_loss == td3.agent.critic_loss == "mse" and cfg.agent.exploration == "gaussian"
    assert cfg.train.pareto_every == 100 and cfg.agent.relabel_weights == 2
    assert cfg.agent.lr == td3.agent.lr == 0.0003
    mo_ddpg, ddpg = (build_config(a, "B", preset="tuned") for a in ("mo-ddpg", "ddpg"))
    assert (mo_ddpg.agent.n_step, ddpg.agent.n_step) == (5, 5)  # MO-DDPG's own section sets it again,
    assert mo_ddpg.agent.n_step_preferences == "behaviour"  # under the behaviour preference alone
    assert (cfg.agent.n_step, td3.agent.n_step) == (3, 3)  # MO-TD3 TD3's steps,
    assert cfg.agent.n_step_preferences == "matched"  # each copy's return cut where its policy parts
    envelope, dqn = (build_config(a, "B", preset="tuned") for a in ("envelope-dqn", "dqn"))
    assert (envelope.agent.lr, dqn.agent.lr) == (0.0001, 0.0003)  # a section overrides what it inherits
    assert build_config("envelope-dqn", "B").agent.double_dqn is True  # from the dqn section
    cfg = build_config("mo-ddpg", "B", settings={"agent.component_scale": [1, 2, 1, 1]})
    assert cfg.agent.component_scale == (1.0, 2.0, 1.0, 1.0)
    for settings, needle in (({"agent.component_scale": [1, 1]}, "agent.component_scale"),
                             ({"agent.component_scale": [1, 0, 1, 1]}, "agent.component_scale"),
                             ({"agent.relabel_weights": 0}, "agent.relabel_weights"),
                             ({"train.pareto_every": -1}, "train.pareto_every")):
        with pytest.raises(ConfigError, match=needle):
            build_config("mo-td3", "B", settings=settings)
    with pytest.raises(ConfigError, match="train.pareto_every needs a multi-objective"):
        build_config("td3", "B", settings={"train.pareto_every": 10})


# ----------------------------------------------------------------------------- training runs

# One environment and one update per step: the most updates per episode, for a tiny budget.
SMALL = {"agent.hidden": [32, 32], "agent.warmup_steps": 500, "agent.batch_size": 32, "agent.buffer_size": 20000,
         "train.num_envs": 1, "agent.train_every": 1,
         "train.chunk_steps": 200, "env.timeout": 20.0, "train.tensorboard": False}
SMOKE_EPISODES = 40


@pytest.fixture(scope="module")
def mo_run(tmp_path_factory):
    """MO-TD3 on the static stage, a tiny budget, Pareto evaluation every 20 episodes."""
    cfg = build_config("mo-td3", "static", episodes=SMOKE_EPISODES, seeds=[0],
                       settings={**SMALL, "train.checkpoint_every": 20, "train.pareto_every": 20,
                                 "train.pareto_episodes": 4, "train.pareto_grid": 1})
    run_dir = tmp_path_factory.mktemp("mo") / "run"
    train(cfg, run_dir, progress=False)
    return cfg, run_dir


@pytest.fixture(scope="module")
def so_run(tmp_path_factory):
    cfg = build_config("td3", "static", episodes=4, seeds=[0],
                       settings={**SMALL, "train.checkpoint_every": 4, "agent.warmup_steps": 100})
    run_dir = tmp_path_factory.mktemp("so") / "run"
    train(cfg, run_dir, progress=False)
    return cfg, run_dir


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_mo_logs_have_the_weights_and_the_training_front(mo_run):
    cfg, run_dir = mo_run
    rows = read_csv(run_dir / "episodes.csv")
    assert len(rows) == SMOKE_EPISODES
    w = np.array([[float(r[c]) for c in WEIGHT_COLUMNS] for r in rows])
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-5)
    assert len({tuple(x) for x in w}) == SMOKE_EPISODES  # a fresh preference each episode
    for r in rows:  # the components still add up to the scalar reward
        assert float(r["reward"]) == pytest.approx(sum(float(r[f"r_{c}"]) for c in
                                                       ("goal", "safety", "speed", "smoothness")), rel=1e-4, abs=0.05)
    front = read_csv(run_dir / "pareto.csv")
    assert [int(r["episode"]) for r in front] == [20, 40]
    for r in front:
        assert 0.0 <= float(r["hypervolume"]) <= 1.0 and 1 <= float(r["cardinality"]) <= 4
        rates = float(r["success_rate"]) + float(r["collision_rate"]) + float(r["timeout_rate"])
        assert rates == pytest.approx(1.0)


def test_safety_and_speed_preferences_of_one_model_behave_differently(mo_run):
    _, run_dir = mo_run
    safe = evaluate_run(run_dir, 20, weights=NAMED_PREFERENCES["safety"])["across_seeds"]
    fast = evaluate_run(run_dir, 20, weights=NAMED_PREFERENCES["speed"])["across_seeds"]
    # Measured at this budget: speed-heavy ~0.17 m/s against safety-heavy ~0.09, clearance 0.14 m vs 0.39 m.
    assert fast["mean_speed"]["mean"] > safe["mean_speed"]["mean"] + 0.03
    assert safe["min_clearance"]["mean"] > fast["min_clearance"]["mean"]


def test_mo_resume_equals_straight_run(tmp_path):
    settings = {**SMALL, "train.checkpoint_every": 3, "train.pareto_every": 2, "train.pareto_episodes": 2,
                "train.pareto_grid": 1, "agent.warmup_steps": 100}
    straight, half = tmp_path / "straight", tmp_path / "half"
    train(build_config("mo-ddpg", "static", episodes=6, seeds=[0, 1], settings=settings), straight, progress=False)
    train(build_config("mo-ddpg", "static", episodes=3, seeds=[0, 1], settings=settings), half, progress=False)
    # A killed run: rows after the checkpoint at 3 (written, not yet checkpointed) must go.
    with open(half / "pareto.csv", "a") as f:
        f.write("0,4,999,0.5,0.5,1.0,0.0,1.0,0.0\n")
    train(build_config("mo-ddpg", "static", episodes=6, seeds=[0, 1], settings=settings), half, resume=True,
          progress=False)

    def rows(d, name):
        return [{k: v for k, v in r.items() if k != "wall_seconds"} for r in read_csv(d / name)]

    assert rows(half, "episodes.csv") == rows(straight, "episodes.csv")
    assert rows(half, "pareto.csv") == rows(straight, "pareto.csv")
    assert [int(r["episode"]) for r in rows(straight, "pareto.csv")] == [2, 2, 4, 4, 6, 6]


def test_front_evaluation_of_a_run(mo_run):
    _, run_dir = mo_run
    s = evaluate_front_run(run_dir, grid=1, episodes=3)
    assert s["weights"] == np.eye(4).tolist() and len(s["preferences"]) == 4
    pts = np.array(s["front"]["points"][0])
    assert pts.shape == (4, 4)
    # The front metrics recomputed from the stored points agree.
    again = pareto.front_metrics(pts, np.eye(4))
    assert s["front"]["per_seed"]["hypervolume"][0] == pytest.approx(again["hypervolume"])
    assert s["front"]["per_seed"]["cardinality"][0] == sum(s["front"]["nondominated"][0])
    # Each preference's returns are the suite's (the same as one evaluation at that weight).
    one = evaluate_run(run_dir, 3, weights=[0, 1, 0, 0])
    assert s["preferences"][1]["across_seeds"]["return_safety"]["mean"] == pytest.approx(
        one["across_seeds"]["return_safety"]["mean"], rel=1e-5)


@pytest.fixture(scope="module")
def mo_run_seed1(mo_run, tmp_path_factory):
    """``mo_run``'s cell again at seed 1, trained apart: the second part of one cell."""
    cfg = dataclasses.replace(mo_run[0], seeds=(1,))
    run_dir = tmp_path_factory.mktemp("mo1") / "run"
    train(cfg, run_dir, progress=False)
    return cfg, run_dir


def test_runs_of_one_cell_trained_apart_are_evaluated_as_one_run_of_all_their_seeds(mo_run, mo_run_seed1, so_run):
    (_, first), (_, second) = mo_run, mo_run_seed1
    pooled = evaluate_front_run([first, second], grid=1, episodes=3)
    alone = [evaluate_front_run(d, grid=1, episodes=3) for d in (first, second)]
    assert pooled["seeds"] == [0, 1] and pooled["suite"]["seeds"] == 2
    assert pooled["run"]["dir"] == str(first) and pooled["run"]["pooled"] == [str(first), str(second)]
    assert "pooled" not in alone[0]["run"]
    for i, one in enumerate(alone):  # each seed plays the suite it plays in its own run's evaluation
        np.testing.assert_allclose(pooled["front"]["points"][i], one["front"]["points"][0], rtol=1e-5, atol=1e-4)
        for p, q in zip(pooled["preferences"], one["preferences"], strict=True):
            assert p["per_seed"]["collision_rate"][i] == q["per_seed"]["collision_rate"][0]
    hv = pooled["front"]["across_seeds"]["hypervolume"]  # reckoned over both runs' seeds
    assert hv["n"] == 2 and hv["mean"] == pytest.approx(
        np.mean([one["front"]["per_seed"]["hypervolume"][0] for one in alone]), rel=1e-5)
    assert pooled["seeds"] != alone[0]["seeds"] and alone[1]["front"]["points"] != alone[0]["front"]["points"]
    with pytest.raises(ConfigError, match="seed 0 is in both"):
        load_pooled_policy([first, first])
    with pytest.raises(ConfigError, match="they differ in algo: 'mo-td3' vs 'td3'"):
        load_pooled_policy([first, so_run[1]])


def assert_one_line_error(res, *needles):
    assert res.exit_code == 2, res.output
    err = res.stderr.strip()
    assert err.startswith("error: ") and len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, err


def test_cli_eval_weights_and_grid(mo_run, so_run, tmp_path):
    _, run_dir = mo_run
    res = cli.invoke(app, ["eval", str(run_dir), "--episodes", "3", "--weights", "1,6,2,1",
                           "--json", str(tmp_path / "e.json")])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "e.json").read_text())["preference"] == pytest.approx([0.1, 0.6, 0.2, 0.1])
    res = cli.invoke(app, ["eval", str(run_dir), "--episodes", "2", "--weights-grid", "1",
                           "--json", str(tmp_path / "f.json")])
    assert res.exit_code == 0, res.output
    assert "hypervolume" in res.output
    assert len(json.loads((tmp_path / "f.json").read_text())["preferences"]) == 4
    for args, needles in ((["--weights", "0.5,0.5"], ["--weights", "4 numbers"]),
                          (["--weights", "-1,1,1,1"], [">= 0"]),
                          (["--weights", "nan,1,1,1"], ["finite"]),
                          (["--weights", "0,0,0,0"], ["zero"]),
                          (["--weights-grid", "0"], ["partitions"]),
                          (["--weights", "1,1,1,1", "--weights-grid", "2"], ["exclude"])):
        assert_one_line_error(cli.invoke(app, ["eval", str(run_dir), "--episodes", "2", *args]), *needles)
    _, so_dir = so_run
    assert_one_line_error(cli.invoke(app, ["eval", str(so_dir), "--weights", "1,1,1,1"]), "single-objective")
    assert_one_line_error(cli.invoke(app, ["eval", str(so_dir), "--weights-grid", "2"]), "single-objective")


def test_cli_eval_pools_runs_of_one_cell(mo_run, mo_run_seed1, so_run, tmp_path):
    (_, first), (_, second), (_, so_dir) = mo_run, mo_run_seed1, so_run
    res = cli.invoke(app, ["eval", str(first), str(second), "--episodes", "3", "--weights", "safety",
                           "--json", str(tmp_path / "p.json")])
    assert res.exit_code == 0, res.output
    pooled = json.loads((tmp_path / "p.json").read_text())
    assert pooled["seeds"] == [0, 1] and pooled["run"]["pooled"] == [str(first), str(second)]
    for i, d in enumerate((first, second)):  # each seed's figures are its own run's
        alone = evaluate_run(d, 3, weights=NAMED_PREFERENCES["safety"])
        for k in ("success_rate", "collision_rate", "return"):
            assert pooled["per_seed"][k][i] == pytest.approx(alone["per_seed"][k][0], rel=1e-6), k
    res = cli.invoke(app, ["eval", str(first), str(second), "--episodes", "2", "--weights-grid", "1",
                           "--json", str(tmp_path / "f.json")])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "f.json").read_text())["front"]["across_seeds"]["hypervolume"]["n"] == 2
    for args, needles in ((["--perturb"], ["--perturb evaluates one run", "2 were given"]),
                          (["--render", str(tmp_path / "r.gif")], ["--render evaluates one run"]),
                          (["--engine", "mujoco"], ["--engine mujoco evaluates one run"])):
        assert_one_line_error(cli.invoke(app, ["eval", str(first), str(second), *args]), *needles)
    assert_one_line_error(cli.invoke(app, ["eval", str(first), str(first)]), "seed 0 is in both")
    assert_one_line_error(cli.invoke(app, ["eval", str(first), str(so_dir)]), "cannot pool", "algo")
    assert not (tmp_path / "r.gif").exists()


def test_cli_compare_and_pareto(mo_run, mo_run_seed1, so_run, tmp_path, monkeypatch):
    (_, mo_dir), (_, so_dir) = mo_run, so_run
    res = cli.invoke(app, ["compare", str(so_dir), str(mo_dir), "--episodes", "3",
                           "--json", str(tmp_path / "c.json"), "--csv", str(tmp_path / "c.csv")])
    assert res.exit_code == 0, res.output
    result = json.loads((tmp_path / "c.json").read_text())
    assert [(r["algo"], r["preference"]) for r in result["rows"]] == [
        ("td3", None), ("mo-td3", "balanced"), ("mo-td3", "safety"), ("mo-td3", "speed")]
    assert len(read_csv(tmp_path / "c.csv")) == 4
    assert result["machines_warning"] is None and "warning" not in res.stderr  # both trained here
    here = describe_machine(this_machine(), cores=False)
    assert list(result["trained_on"].values()) == [[here], [here]]
    # the same single-objective run as if trained on another CPU type: a warning naming both
    foreign = tmp_path / "foreign"
    shutil.copytree(so_dir, foreign)
    rows = read_machines(foreign / "machines.csv")
    write_csv(foreign / "machines.csv", MACHINE_COLUMNS,
              [[str(r[c]) for c in MACHINE_COLUMNS] for r in [{**rows[0], "cpu": "Another CPU"}]])
    res = cli.invoke(app, ["compare", str(foreign), str(mo_dir), "--episodes", "2", "--preferences", "balanced"])
    assert res.exit_code == 0, res.output
    (line,) = [x for x in res.stderr.splitlines() if x.startswith("warning: ")]  # the CLI's one warning line
    assert line.startswith("warning: these runs were trained on 2 machine types") and "Another CPU" in line
    assert_one_line_error(cli.invoke(app, ["compare", str(mo_dir), "--preferences", "careful"]), "careful")

    out = tmp_path / "pareto"
    res = cli.invoke(app, ["pareto", str(mo_dir), "--against", str(so_dir), "--grid", "1", "--sweep", "3",
                           "--episodes", "2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    for name in ("pareto.json", "front.png", "front.csv", "safety_sweep.png", "safety_sweep.csv",
                 "hypervolume_training.png", "hypervolume_training.csv"):
        assert (out / name).stat().st_size > 0, name
    report = json.loads((out / "pareto.json").read_text())
    assert report["single_objective"][0]["label"] == "td3"
    assert report["machines_warning"] is None and "warning" not in res.stderr  # both runs trained here
    assert math.isfinite(report["single_objective"][0]["dominance_margin"])
    claims = report["claims"]  # the claims module's, on the same evaluation
    so = report["single_objective"][0]
    assert claims["dominance"][str(so_dir)]["margin"] == pytest.approx(so["dominance_margin"])
    assert claims["sweep"]["w_safety"] == pytest.approx([0.0, 0.5, 1.0]) and isinstance(claims["met"], bool)
    assert len(report["front"]["weights"]) == 4 and "the paper's claim" in res.output
    sweep = read_csv(out / "safety_sweep.csv")
    assert [float(r["w_safety"]) for r in sweep] == [0.0, 0.5, 1.0]
    assert_one_line_error(cli.invoke(app, ["pareto", str(so_dir), "--out", str(tmp_path / "x")]), "single-objective")
    # two runs of one cell, seeds trained apart: one report of all their seeds, where --out says
    res = cli.invoke(app, ["pareto", str(mo_dir), str(mo_run_seed1[1]), "--grid", "1", "--sweep", "3",
                           "--episodes", "2", "--out", str(tmp_path / "pooled")])
    assert res.exit_code == 0, res.output
    assert "2 seed(s)" in res.output
    pooled = json.loads((tmp_path / "pooled" / "pareto.json").read_text())
    assert pooled["front"]["seeds"] == [0, 1] and pooled["claims"]["grid"]["hypervolume"]["n"] == 2
    assert set(pooled["trained_on"]) == {str(mo_dir), str(mo_run_seed1[1])}
    curve = read_csv(tmp_path / "pooled" / "hypervolume_training.csv")  # one line over both runs' seeds
    assert len({r["run"] for r in curve}) == 1 and curve[0]["run"].endswith(" (2 runs pooled)")
    assert {r["seeds"] for r in curve} == {"2"}
    alone = {r["episode"]: float(r["hypervolume_mean"]) for r in read_csv(out / "hypervolume_training.csv")}
    seed1 = {int(r["episode"]): r["hypervolume"] for r in read_pareto_log(mo_run_seed1[1])}
    for r in curve:
        assert float(r["hypervolume_mean"]) == pytest.approx((alone[r["episode"]] + seed1[int(r["episode"])]) / 2)
    assert_one_line_error(cli.invoke(app, ["pareto", str(mo_dir), str(mo_run_seed1[1])]), "--out", "2 runs pooled")
    assert_one_line_error(cli.invoke(app, ["pareto", str(mo_dir), str(so_dir), "--out", str(tmp_path / "y")]),
                          "cannot pool", "algo")
    # Without --out the report goes beside its run (two runs' reports never overwrite each
    # other), and replacing the run clears it with the run's other files.
    copy = tmp_path / "copy"
    shutil.copytree(mo_dir, copy)
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")  # where the old default, ./pareto, would have gone
    res = cli.invoke(app, ["pareto", str(copy), "--against", str(foreign), "--grid", "1", "--sweep", "3",
                           "--episodes", "2"])
    assert res.exit_code == 0, res.output
    (line,) = [x for x in res.stderr.splitlines() if x.startswith("warning: ")]
    assert line.startswith("warning: these runs were trained on 2 machine types")
    written = json.loads((copy / "pareto" / "pareto.json").read_text())
    assert written["trained_on"][str(copy)] == [here] and "Another CPU" in written["machines_warning"]
    (foreign_type,) = written["trained_on"][str(foreign)]
    assert foreign_type.startswith("Another CPU")
    beside = written["front"]
    assert beside.pop("run")["dir"] == str(copy)
    assert beside == {k: v for k, v in report["front"].items() if k != "run"}  # the same evaluation
    assert list((tmp_path / "cwd").iterdir()) == []
    rundir.clear_run(copy)
    assert sorted(p.name for p in copy.iterdir()) == []
    # plot on a multi-objective run: the usual figures plus the hypervolume over training.
    res = cli.invoke(app, ["plot", str(mo_dir), "--out", str(tmp_path / "fig"), "--window", "10"])
    assert res.exit_code == 0, res.output
    rows = read_csv(tmp_path / "fig" / "hypervolume_training.csv")
    assert [int(r["episode"]) for r in rows] == [20, 40]
    logged = [float(r["hypervolume"]) for r in read_csv(mo_dir / "pareto.csv")]
    assert [float(r["hypervolume_mean"]) for r in rows] == pytest.approx(logged)


def test_cli_train_mo_algorithm(tmp_path):
    out = tmp_path / "run"
    args = ["train", "--algo", "envelope-dqn", "--stage", "static", "--episodes", "2", "--no-progress",
            "--out", str(out)]
    for k, v in {**SMALL, "agent.warmup_steps": 50, "train.pareto_every": 2, "train.pareto_episodes": 1,
                 "train.pareto_grid": 1, "train.tensorboard": True}.items():
        args += ["--set", f"{k}={json.dumps(v)}"]
    res = cli.invoke(app, args)
    assert res.exit_code == 0, res.output
    rows = read_csv(out / "episodes.csv")
    assert list(rows[0])[-4:] == list(WEIGHT_COLUMNS)
    front = read_csv(out / "pareto.csv")
    assert len(front) == 1
    # TensorBoard has the preference of every episode and the training front.
    from test_training import _tensorboard_scalars

    scalars = _tensorboard_scalars(out / "tb")
    for r in rows:
        assert scalars[("preference/w_safety", int(r["episode"]))] == pytest.approx(float(r["w_safety"]), rel=1e-5)
    assert scalars[("pareto/hypervolume", 2)] == pytest.approx(float(front[0]["hypervolume"]), rel=1e-5, abs=1e-6)
    shutil.rmtree(out)
