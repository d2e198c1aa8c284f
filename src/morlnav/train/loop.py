"""The compiled training loop: one environment per seed, ``lax.scan`` over steps.

Everything a seed's training needs is one pytree, :class:`TrainCarry`; the seeds of a run
share a leading axis, and a chunk of ``chunk_steps`` environment steps of all of them is
one jitted pure function ``chunk(carries, target_episodes)`` (acting and simulating are
``vmap``-ed; the update is a conditional around a ``vmap``, see :func:`make_step`). A seed
that has completed ``target_episodes`` stops exactly there: its later steps in the chunk
leave the carry unchanged, so a run stopped at episode N and resumed is step-for-step the
run that never stopped, whatever the chunking.

Per step: act (uniform random during warm-up, the behaviour policy after), step the
simulator, store the transition, update the agent (every ``train_every`` steps,
``gradient_steps`` times, once warm-up is over), and when the episode ends emit its
record and reset the environment.

Timeouts are truncations: the transition is stored with ``done = 0`` and bootstrapped,
unless ``timeout_terminal`` (the reference code's treatment) stores ``done = 1``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from morlnav.agents import replay as rb
from morlnav.agents.base import Agent, AgentConfig
from morlnav.sim import core
from morlnav.sim.core import OBS_SIZE
from morlnav.sim.params import EnvParams

# Episode record fields emitted per step (valid only where ``valid``).
RECORD_FIELDS = ("episode", "reward", "outcome", "steps", "total_steps", "sim_seconds", "replay_size",
                 "critic_loss", "actor_loss", "r_goal", "r_safety", "r_speed", "r_smoothness",
                 "path_length", "min_clearance", "weights")


class EpisodeSums(NamedTuple):
    reward: jax.Array  # () raw scalar return
    components: jax.Array  # (4,) raw component returns
    path_length: jax.Array
    min_clearance: jax.Array
    critic_sum: jax.Array
    critic_n: jax.Array
    actor_sum: jax.Array
    actor_n: jax.Array


class Carry(NamedTuple):
    agent: Any
    replay: rb.Replay
    env_state: core.EnvState
    obs: jax.Array
    key: jax.Array
    total_steps: jax.Array  # () int32, environment steps of this seed
    episodes: jax.Array  # () int32, completed episodes


def _fresh_sums() -> EpisodeSums:
    z = jnp.float32(0.0)
    return EpisodeSums(z, jnp.zeros(4, jnp.float32), z, jnp.float32(jnp.inf), z, z, z, z)


class TrainCarry(NamedTuple):
    run: Carry
    sums: EpisodeSums


def init_carry(agent: Agent, cfg: AgentConfig, params: EnvParams, seed) -> TrainCarry:
    """A seed's starting point: fresh agent, empty buffer, first episode reset."""
    key = jax.random.PRNGKey(seed)
    k_agent, k_reset, k_loop = jax.random.split(key, 3)
    obs, env_state = core.reset(k_reset, params)
    run = Carry(
        agent=agent.init(k_agent),
        replay=rb.init(cfg.buffer_size, OBS_SIZE, agent.stored_action_dim),
        env_state=env_state, obs=obs, key=k_loop,
        total_steps=jnp.int32(0), episodes=jnp.int32(0),
    )
    return TrainCarry(run, _fresh_sums())


def _where(pred, new, old):
    return jax.tree.map(lambda a, b: jnp.where(pred, a, b), new, old)


def make_step(agent: Agent, cfg: AgentConfig, params: EnvParams, timeout_terminal: bool = False):
    """``step(carries, target_episodes) -> (carries, records)`` over a leading seed axis (pure)."""

    def run_updates(agent_state, batches, keys):
        def one(carry, batch_and_key):
            state, c_sum, a_sum, a_n = carry
            batch, k = batch_and_key
            state, m = agent.update(state, batch, k)
            a_loss = jnp.where(m["actor_updated"] > 0, m["actor_loss"], 0.0)
            return (state, c_sum + m["critic_loss"], a_sum + a_loss, a_n + m["actor_updated"]), None

        zero = jnp.float32(0.0)
        (state, c_sum, a_sum, a_n), _ = jax.lax.scan(one, (agent_state, zero, zero, zero), (batches, keys))
        return state, c_sum, jnp.float32(cfg.gradient_steps), a_sum, a_n

    def skip_updates(agent_state, batches, keys):
        zero = jnp.float32(0.0)
        return agent_state, zero, zero, zero, zero

    def act(tc: TrainCarry, target_episodes):
        """Act, step the simulator, store the transition; say whether an update is due."""
        c, sums = tc
        active = c.episodes < target_episodes
        k_next, k_act, k_rand, k_env, k_upd, k_reset = jax.random.split(c.key, 6)

        # Act: uniform during warm-up, the behaviour policy after.
        warm = c.total_steps < cfg.warmup_steps
        rand_env, rand_stored = agent.random_action(k_rand)
        expl_env, expl_stored, agent_state = agent.explore(c.agent, c.obs, k_act, c.total_steps)
        env_action = jnp.where(warm, rand_env, expl_env)
        stored_action = jnp.where(warm, rand_stored, expl_stored)
        agent_state = _where(active, agent_state, c.agent)

        obs2, env_state2, reward, terminated, truncated, info = core.step(k_env, c.env_state, env_action, params)
        done = terminated | truncated if timeout_terminal else terminated
        replay = rb.add(c.replay, c.obs, stored_action, info["reward_components"], obs2,
                        done.astype(jnp.float32), active=active)
        total_steps = c.total_steps + active.astype(jnp.int32)
        due = (active & (total_steps > cfg.warmup_steps) & (replay.size >= cfg.batch_size)
               & (total_steps % cfg.train_every == 0))
        k_sample, k_update = jax.random.split(k_upd)
        batches = jax.vmap(lambda k: rb.sample(k, replay, cfg.batch_size))(
            jax.random.split(k_sample, cfg.gradient_steps))
        stepped = (obs2, env_state2, reward, terminated, truncated, info, k_next, k_reset)
        c = c._replace(agent=agent_state, replay=replay, total_steps=total_steps)
        return TrainCarry(c, sums), active, due, batches, jax.random.split(k_update, cfg.gradient_steps), stepped

    def finish(tc: TrainCarry, active, losses, stepped):
        """Accumulate the episode, emit its record when it ends, reset."""
        c, sums = tc
        obs2, env_state2, reward, terminated, truncated, info, k_next, k_reset = stepped
        c_sum, c_n, a_sum, a_n = losses
        sums2 = EpisodeSums(
            reward=sums.reward + reward,
            components=sums.components + info["reward_components"],
            path_length=sums.path_length + jnp.linalg.norm(env_state2.pos - c.env_state.pos),
            min_clearance=jnp.minimum(sums.min_clearance, info["min_obstacle_dist"]),
            critic_sum=sums.critic_sum + c_sum, critic_n=sums.critic_n + c_n,
            actor_sum=sums.actor_sum + a_sum, actor_n=sums.actor_n + a_n,
        )
        finished = active & (terminated | truncated)
        nan = jnp.float32(jnp.nan)
        record = {
            "valid": finished,
            "episode": c.episodes + 1,
            "reward": sums2.reward,
            "outcome": info["outcome"],
            "steps": env_state2.steps,
            "total_steps": c.total_steps,
            "sim_seconds": env_state2.time,
            "replay_size": c.replay.size,
            "critic_loss": jnp.where(sums2.critic_n > 0, sums2.critic_sum / jnp.maximum(sums2.critic_n, 1), nan),
            "actor_loss": jnp.where(sums2.actor_n > 0, sums2.actor_sum / jnp.maximum(sums2.actor_n, 1), nan),
            "r_goal": sums2.components[0], "r_safety": sums2.components[1],
            "r_speed": sums2.components[2], "r_smoothness": sums2.components[3],
            "path_length": sums2.path_length,
            "min_clearance": sums2.min_clearance,
            # The episode's preference (multi-objective agents); NaN for a scalar learner.
            "weights": (agent.preference(c.agent) if agent.preference is not None
                        else jnp.full(4, jnp.nan, jnp.float32)),
        }

        # Episode over: next episode from a fresh reset, exploration noise restarted (and,
        # multi-objective, a new preference drawn).
        obs_r, state_r = core.reset(k_reset, params)
        new = c._replace(
            agent=_where(finished, agent.episode_start(c.agent, jax.random.fold_in(k_reset, 1)), c.agent),
            env_state=_where(finished, state_r, env_state2),
            obs=jnp.where(finished, obs_r, obs2),
            key=k_next,
            episodes=c.episodes + finished.astype(jnp.int32),
        )
        new_sums = _where(finished, _fresh_sums(), sums2)
        # A seed that has reached its target keeps its carry exactly.
        new = new._replace(env_state=_where(active, new.env_state, c.env_state),
                           obs=jnp.where(active, new.obs, c.obs),
                           key=jnp.where(active, new.key, c.key))
        return TrainCarry(new, _where(active, new_sums, sums)), record

    def masked_updates(agent_state, batches, keys, due):
        new, *losses = run_updates(agent_state, batches, keys)
        return _where(due, new, agent_state), *(jnp.where(due, x, 0.0) for x in losses)

    def step(tcs: TrainCarry, target_episodes):
        """One environment step of every seed (leading axis), then their updates.

        The update is a real conditional outside ``vmap`` (inside, ``cond`` would become a
        select and every step would pay for an update): none during warm-up or between
        ``train_every`` steps; a per-seed mask only while seeds disagree (the end of a run).
        """
        tcs, active, due, batches, keys, stepped = jax.vmap(act, in_axes=(0, None))(tcs, target_episodes)
        agents = tcs.run.agent

        def all_seeds(a):
            return jax.vmap(run_updates)(a, batches, keys)

        def some_seeds(a):
            return jax.vmap(masked_updates)(a, batches, keys, due)

        def no_seed(a):
            return jax.vmap(skip_updates)(a, batches, keys)

        agents, *losses = jax.lax.cond(
            jnp.all(due), all_seeds,
            lambda a: jax.lax.cond(jnp.any(due), some_seeds, no_seed, a), agents)
        tcs = tcs._replace(run=tcs.run._replace(agent=agents))
        return jax.vmap(finish)(tcs, active, tuple(losses), stepped)

    return step


def make_chunk(agent: Agent, cfg: AgentConfig, params: EnvParams, chunk_steps: int, timeout_terminal: bool = False):
    """``chunk(carries, target_episodes) -> (carries, records)`` over a leading seed axis,
    jitted, the carries donated (the replay buffers are updated in place)."""
    step = make_step(agent, cfg, params, timeout_terminal)

    def chunk(tcs, target_episodes):
        tcs, records = jax.lax.scan(lambda c, _: step(c, target_episodes), tcs, None, length=chunk_steps)
        return tcs, jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), records)  # (seeds, steps)

    return jax.jit(chunk, donate_argnums=0)
