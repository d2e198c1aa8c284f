"""The compiled training loop: one environment per seed, ``lax.scan`` over steps.

Everything a seed's training needs is one pytree, :class:`TrainCarry`; the seeds of a run
share a leading axis, and a chunk of ``chunk_steps`` environment steps of all of them is
one jitted pure function ``chunk(carries, target_episodes)``. One step of every seed is:

1. :func:`act` (``vmap``-ed): act (uniform random during warm-up, the behaviour policy
   after), step the simulator, store the :class:`Transition`, say whether an update is due;
2. :func:`update_agents`: ``gradient_steps`` updates of the seeds that are due, a real
   conditional *outside* the ``vmap`` (inside, ``cond`` becomes a select and every step
   would pay for an update);
3. :func:`end_step` (``vmap``-ed): accumulate the episode's :class:`EpisodeStats`, emit its
   :class:`EpisodeRecord` when it ends and start the next episode; a seed that has
   completed ``target_episodes`` is frozen by one select over its carry (:func:`freeze`).

A seed stops exactly at its target, so a run stopped at episode N and resumed is step for
step the run that never stopped, whatever the chunking.

Timeouts are truncations: the transition is stored with ``done = 0`` and bootstrapped,
unless ``timeout_terminal`` (the reference code's treatment) stores ``done = 1``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from morlnav.agents import replay as rb
from morlnav.agents.base import Agent, AgentSettings
from morlnav.sim import core
from morlnav.sim.core import OBS_SIZE
from morlnav.sim.episode import EpisodeStats, add_step, start_stats
from morlnav.sim.params import EnvParams
from morlnav.sim.rewards import N_OBJECTIVES


class RunState(NamedTuple):
    """A seed's training state between steps."""

    agent: Any
    replay: rb.Replay
    env_state: core.EnvState
    obs: jax.Array
    key: jax.Array
    total_steps: jax.Array  # () int32, environment steps of this seed
    episodes: jax.Array  # () int32, completed episodes


class LossSums(NamedTuple):
    """The losses of the current episode's updates."""

    critic_sum: jax.Array
    critic_n: jax.Array
    actor_sum: jax.Array
    actor_n: jax.Array


class TrainCarry(NamedTuple):
    """A seed's whole training state; the order of its fields is the order of a checkpoint's arrays."""

    run: RunState
    stats: EpisodeStats  # of the episode in progress (raw reward units)
    losses: LossSums


class StepKeys(NamedTuple):
    next: jax.Array  # the seed's key for the next step
    act: jax.Array
    random_action: jax.Array
    env: jax.Array
    update: jax.Array
    reset: jax.Array


class Transition(NamedTuple):
    obs: jax.Array
    action: jax.Array  # as stored (DQN: the action index)
    reward: jax.Array  # (N_OBJECTIVES,) raw components
    next_obs: jax.Array
    done: jax.Array  # bootstrapping mask


class SimStep(NamedTuple):
    """What the simulator returned for one step."""

    obs: jax.Array
    env_state: core.EnvState
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    info: dict


class Acted(NamedTuple):
    """What :func:`act` hands to the update and to :func:`end_step`."""

    carry: TrainCarry  # agent, replay and step count advanced
    active: jax.Array  # the seed has not reached its target
    due: jax.Array  # an update is due
    batches: rb.Batch  # (gradient_steps, batch) sampled transitions
    update_keys: jax.Array  # (gradient_steps,) keys
    sim: SimStep
    keys: StepKeys


class EpisodeRecord(NamedTuple):
    """One step's record: the episode that ended at it (meaningful where ``valid``)."""

    valid: jax.Array
    episode: jax.Array
    reward: jax.Array
    outcome: jax.Array
    steps: jax.Array
    total_steps: jax.Array
    sim_seconds: jax.Array
    replay_size: jax.Array
    critic_loss: jax.Array
    actor_loss: jax.Array
    components: jax.Array  # (N_OBJECTIVES,)
    path_length: jax.Array
    min_clearance: jax.Array
    weights: jax.Array  # (N_OBJECTIVES,) the episode's preference; NaN for a scalar learner


def no_losses() -> LossSums:
    z = jnp.float32(0.0)
    return LossSums(z, z, z, z)


def init_carry(agent: Agent, cfg: AgentSettings, params: EnvParams, seed) -> TrainCarry:
    """A seed's starting point: fresh agent, empty buffer, first episode reset."""
    key = jax.random.PRNGKey(seed)
    k_agent, k_reset, k_loop = jax.random.split(key, 3)
    obs, env_state = core.reset(k_reset, params)
    run = RunState(
        agent=agent.init(k_agent),
        replay=rb.init(cfg.buffer_size, OBS_SIZE, agent.stored_action_dim),
        env_state=env_state, obs=obs, key=k_loop,
        total_steps=jnp.int32(0), episodes=jnp.int32(0),
    )
    return TrainCarry(run, start_stats(), no_losses())


def select(pred, new, old):
    """``new`` where ``pred``, else ``old``, leaf by leaf."""
    return jax.tree.map(lambda a, b: jnp.where(pred, a, b), new, old)


def freeze(active, new: TrainCarry, old: TrainCarry) -> TrainCarry:
    """A seed past its target keeps its carry exactly: one select over all of it but the
    replay buffer (a select there would copy the buffer every step; :func:`act` writes a
    frozen seed's old row back instead)."""
    def without_replay(tc):
        return tc._replace(run=tc.run._replace(replay=None))

    kept = select(active, without_replay(new), without_replay(old))
    return kept._replace(run=kept.run._replace(replay=new.run.replay))


def act(agent: Agent, cfg: AgentSettings, params: EnvParams, timeout_terminal: bool, tc: TrainCarry,
        target_episodes) -> Acted:
    """Act, step the simulator, store the transition; say whether an update is due."""
    run = tc.run
    active = run.episodes < target_episodes
    keys = StepKeys(*jax.random.split(run.key, 6))
    warm = run.total_steps < cfg.warmup_steps
    rand_env, rand_stored = agent.random_action(keys.random_action)
    expl_env, expl_stored, agent_state = agent.explore(run.agent, run.obs, keys.act, run.total_steps)
    env_action = jnp.where(warm, rand_env, expl_env)
    sim = SimStep(*core.step(keys.env, run.env_state, env_action, params))
    done = sim.terminated | sim.truncated if timeout_terminal else sim.terminated
    t = Transition(run.obs, jnp.where(warm, rand_stored, expl_stored), sim.info["reward_components"], sim.obs,
                   done.astype(jnp.float32))
    replay = rb.add(run.replay, *t, active=active)
    total_steps = run.total_steps + active.astype(jnp.int32)
    due = (active & (total_steps > cfg.warmup_steps) & (replay.size >= cfg.batch_size)
           & (total_steps % cfg.train_every == 0))
    k_sample, k_update = jax.random.split(keys.update)
    batches = jax.vmap(lambda k: rb.sample(k, replay, cfg.batch_size))(jax.random.split(k_sample, cfg.gradient_steps))
    run = run._replace(agent=agent_state, replay=replay, total_steps=total_steps)
    return Acted(tc._replace(run=run), active, due, batches, jax.random.split(k_update, cfg.gradient_steps), sim,
                 keys)


def run_updates(agent: Agent, cfg: AgentSettings, agent_state, batches, keys):
    """``gradient_steps`` updates of one seed's agent: ``(state, LossSums)``."""

    def one(carry, batch_and_key):
        state, losses = carry
        batch, k = batch_and_key
        state, m = agent.update(state, batch, k)
        actor = jnp.where(m["actor_updated"] > 0, m["actor_loss"], 0.0)
        return (state, LossSums(losses.critic_sum + m["critic_loss"], losses.critic_n,
                                losses.actor_sum + actor, losses.actor_n + m["actor_updated"])), None

    (state, losses), _ = jax.lax.scan(one, (agent_state, no_losses()), (batches, keys))
    return state, losses._replace(critic_n=jnp.float32(cfg.gradient_steps))


def update_agents(agent: Agent, cfg: AgentSettings, agents, batches, keys, due):
    """The updates of every seed (leading axis) that is due: ``(agents, LossSums)``.

    No update runs during warm-up or between ``train_every`` steps; a per-seed mask only
    while seeds disagree (at the end of a run, or on different episode lengths).
    """

    def all_seeds(a):
        return jax.vmap(lambda s, b, k: run_updates(agent, cfg, s, b, k))(a, batches, keys)

    def some_seeds(a):
        def masked(s, b, k, d):
            new, losses = run_updates(agent, cfg, s, b, k)
            return select(d, new, s), jax.tree.map(lambda x: jnp.where(d, x, 0.0), losses)

        return jax.vmap(masked)(a, batches, keys, due)

    def no_seed(a):
        return a, jax.vmap(lambda _: no_losses())(due)

    return jax.lax.cond(jnp.all(due), all_seeds,
                        lambda a: jax.lax.cond(jnp.any(due), some_seeds, no_seed, a), agents)


def episode_record(agent: Agent, tc: TrainCarry, stats: EpisodeStats, losses: LossSums, sim: SimStep,
                   finished) -> EpisodeRecord:
    """The record of the episode that ``sim`` ended (if ``finished``)."""
    nan = jnp.float32(jnp.nan)
    run = tc.run
    return EpisodeRecord(
        valid=finished, episode=run.episodes + 1, reward=stats.reward, outcome=sim.info["outcome"],
        steps=sim.env_state.steps, total_steps=run.total_steps, sim_seconds=sim.env_state.time,
        replay_size=run.replay.size,
        critic_loss=jnp.where(losses.critic_n > 0, losses.critic_sum / jnp.maximum(losses.critic_n, 1), nan),
        actor_loss=jnp.where(losses.actor_n > 0, losses.actor_sum / jnp.maximum(losses.actor_n, 1), nan),
        components=stats.components, path_length=stats.path_length, min_clearance=stats.min_clearance,
        weights=(agent.preference(run.agent) if agent.preference is not None
                 else jnp.full(N_OBJECTIVES, jnp.nan, jnp.float32)),
    )


def end_step(agent: Agent, params: EnvParams, before: TrainCarry, acted: Acted, update_losses: LossSums):
    """Accumulate the episode, emit its record when it ends, reset; freeze a finished seed."""
    tc, sim, keys = acted.carry, acted.sim, acted.keys
    run = tc.run
    stats = add_step(tc.stats, sim.reward, sim.info, run.env_state.pos, sim.env_state.pos)
    losses = jax.tree.map(jnp.add, tc.losses, update_losses)
    finished = acted.active & (sim.terminated | sim.truncated)
    record = episode_record(agent, tc, stats, losses, sim, finished)
    # Episode over: the next one from a fresh reset, exploration noise restarted (and,
    # multi-objective, a new preference drawn).
    obs_r, state_r = core.reset(keys.reset, params)
    run = run._replace(
        agent=select(finished, agent.episode_start(run.agent, jax.random.fold_in(keys.reset, 1)), run.agent),
        env_state=select(finished, state_r, sim.env_state),
        obs=jnp.where(finished, obs_r, sim.obs),
        key=keys.next,
        episodes=run.episodes + finished.astype(jnp.int32),
    )
    new = TrainCarry(run, select(finished, start_stats(), stats), select(finished, no_losses(), losses))
    return freeze(acted.active, new, before), record


def make_step(agent: Agent, cfg: AgentSettings, params: EnvParams, timeout_terminal: bool = False):
    """``step(carries, target_episodes) -> (carries, records)`` over a leading seed axis (pure)."""

    def step(tcs: TrainCarry, target_episodes):
        acted = jax.vmap(lambda tc: act(agent, cfg, params, timeout_terminal, tc, target_episodes))(tcs)
        agents, losses = update_agents(agent, cfg, acted.carry.run.agent, acted.batches, acted.update_keys,
                                       acted.due)
        acted = acted._replace(carry=acted.carry._replace(run=acted.carry.run._replace(agent=agents)))
        return jax.vmap(lambda b, a, u: end_step(agent, params, b, a, u))(tcs, acted, losses)

    return step


def make_chunk(agent: Agent, cfg: AgentSettings, params: EnvParams, chunk_steps: int, timeout_terminal: bool = False):
    """``chunk(carries, target_episodes) -> (carries, records)`` over a leading seed axis,
    jitted, the carries donated (the replay buffers are updated in place)."""
    step = make_step(agent, cfg, params, timeout_terminal)

    def chunk(tcs, target_episodes):
        tcs, records = jax.lax.scan(lambda c, _: step(c, target_episodes), tcs, None, length=chunk_steps)
        return tcs, jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), records)  # (seeds, steps)

    return jax.jit(chunk, donate_argnums=0)
