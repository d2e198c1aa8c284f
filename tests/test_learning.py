"""Learning smoke test: a tiny DQN on the empty arena beats the random policy clearly.

Small budget (250 episodes of at most 20 s, 32-unit networks, two seeds in one program):
the uniformly random policy reaches no goal of the evaluation suite; the trained greedy
policy reaches some, and the last training episodes (epsilon-greedy) succeed often.
"""

from __future__ import annotations

import csv

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from morlnav.api import train
from morlnav.evaluate.run import evaluate_run
from morlnav.evaluate.suite import evaluate
from morlnav.runs.config import build_config, env_params

# One environment and one update per step: the most updates per episode, for a small budget.
SETTINGS = {"agent.hidden": [32, 32], "agent.warmup_steps": 1000, "agent.buffer_size": 20000,
            "train.num_envs": 1, "agent.train_every": 1,
            "env.timeout": 20.0, "train.tensorboard": False, "train.checkpoint_every": 250}


def _random_policy(weight, obs):
    """Uniform actions, a deterministic function of the observation (the suite is greedy)."""
    bits = jax.lax.bitcast_convert_type(jnp.sum(obs * weight), jnp.int32)
    return jax.random.uniform(jax.random.fold_in(jax.random.PRNGKey(0), bits), (2,), minval=-1.0, maxval=1.0)


@pytest.mark.xla_optimized  # thousands of updates: unoptimised programs would cost it 1.5x
def test_tiny_dqn_beats_random_on_empty(tmp_path):
    cfg = build_config("dqn", "empty", preset="tuned", episodes=250, seeds=[0, 1], settings=SETTINGS)
    train(cfg, tmp_path / "run", progress=False)

    random = evaluate(env_params(cfg), _random_policy, jnp.ones((1,)), episodes=50)["across_seeds"]
    trained = evaluate_run(tmp_path / "run", 50)["across_seeds"]
    assert random["success_rate"]["mean"] <= 0.02
    assert trained["success_rate"]["mean"] >= random["success_rate"]["mean"] + 0.08

    with open(tmp_path / "run" / "episodes.csv") as f:
        rows = [r for r in csv.DictReader(f) if int(r["episode"]) > 200]
    training_success = np.mean([r["outcome"] == "SUCCESS" for r in rows])
    assert training_success >= 0.25, training_success
