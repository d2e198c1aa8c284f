"""Train Stable-Baselines3 agents on morlnav's Gymnasium envs, unchanged.

Stable-Baselines3 and torch are not dependencies of morlnav; install them yourself:

    pip install torch stable-baselines3
    python examples/sb3_ppo.py --timesteps 20000

Checks both action spaces with SB3's ``check_env``, trains PPO on ``morlnav/StageEmpty-v0``,
evaluates it (SB3's ``evaluate_policy``, then morlnav's fixed suite, the episodes morlnav's
own agents are scored on), and (unless ``--dqn-timesteps 0``) trains DQN briefly on the
discrete id.
"""

import argparse

import gymnasium as gym
import rich
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

import morlnav  # noqa: F401  (registers the ids)
from morlnav.evaluate import evaluate_policy as evaluate_on_suite
from morlnav.evaluate import format_table

CONTINUOUS, DISCRETE = "morlnav/StageEmpty-v0", "morlnav/StageEmpty-Discrete-v0"


def evaluate(model, env_id: str, episodes: int, seed: int) -> None:
    env = make_vec_env(env_id, n_envs=1, seed=seed + 1000)  # Monitor-wrapped
    successes = []

    def count_success(locals_, _globals):
        info = locals_["info"]
        if locals_["done"] and "episode" in info:  # a real episode end (Monitor's record)
            successes.append(bool(info["is_success"]))

    mean, std = evaluate_policy(model, env, n_eval_episodes=episodes, callback=count_success)
    rate = sum(successes) / max(len(successes), 1)
    print(f"{type(model).__name__} on {env_id}: mean reward {mean:.2f} +/- {std:.2f}, "
          f"success rate {rate:.0%} over {len(successes)} episodes")
    env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=20_000, help="PPO training steps")
    parser.add_argument("--dqn-timesteps", type=int, default=5_000, help="DQN training steps (0 skips DQN)")
    parser.add_argument("--episodes", type=int, default=20, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    for env_id in (CONTINUOUS, DISCRETE):
        check_env(gym.make(env_id).unwrapped)
        print(f"check_env passed: {env_id}")

    ppo = PPO("MlpPolicy", make_vec_env(CONTINUOUS, n_envs=4, seed=args.seed), seed=args.seed, verbose=0)
    ppo.learn(total_timesteps=args.timesteps)
    evaluate(ppo, CONTINUOUS, args.episodes, args.seed)
    rich.print(format_table(evaluate_on_suite(ppo, "empty", episodes=args.episodes)))  # morlnav's suite

    if args.dqn_timesteps > 0:
        dqn = DQN("MlpPolicy", make_vec_env(DISCRETE, n_envs=1, seed=args.seed), seed=args.seed,
                  learning_starts=1_000, verbose=0)
        dqn.learn(total_timesteps=args.dqn_timesteps)
        evaluate(dqn, DISCRETE, args.episodes, args.seed)


if __name__ == "__main__":
    main()
