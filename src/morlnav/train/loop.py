"""The compiled training loop: ``E`` environments per seed, ``lax.scan`` over steps.

Everything a seed's training needs is one pytree, :class:`TrainCarry`; the seeds of a run
share a leading axis, and a chunk of ``chunk_steps`` steps of all of them is one jitted
pure function ``chunk(carries, target_episodes)``. A seed steps its ``E = num_envs``
environments together (one ``vmap``-ed simulator call, one batched forward pass); the
per-environment leaves (simulator state, observation, episode statistics, the agent's
``episode_state`` fields) carry an axis of ``E`` after the seed axis, and none when
``E = 1`` (so one environment is exactly the loop that had only one). One step of every
seed is:

1. :func:`act` (``vmap``-ed over seeds): act in every environment (uniform random during
   warm-up, the behaviour policy after), step them, store the ``E`` transitions, count the
   updates due;
2. :func:`update_agents`: the seeds' gradient updates, a real conditional *outside* the
   ``vmap`` (inside, ``cond`` becomes a select and every step would pay for an update);
3. :func:`end_step`: accumulate each environment's :class:`EpisodeStats`, number and emit
   the :class:`EpisodeRecord` of every episode that ended, reset those environments
   (the resets computed only on a step where one ended: :func:`fresh_resets`); a seed
   that has completed ``target_episodes`` is frozen by one select over its carry
   (:func:`freeze`).

**The update ratio.** Transitions are counted over the ``E`` environments
(``total_steps``); after ``warmup_steps`` of them, every ``train_every`` transitions make
a round of ``gradient_steps`` updates: ``gradient_steps / train_every`` updates per
collected transition, whatever ``E`` (a step of ``E`` transitions makes all the rounds
that fall into it).

**Episodes** are numbered in the order they end (environments in index order within a
step). A seed stops when ``target_episodes`` have ended; with ``E > 1`` several can end
in the stopping step, and those numbered past the target wait in the carry
(``pending``) and are emitted first by the next chunk that allows them. So a run stopped
at episode N and resumed is step for step, and record for record, the run that never
stopped; at the run's end the episodes still in flight (and any pending) are discarded.

Timeouts are truncations: the transition is stored with ``done = 0`` and bootstrapped,
unless ``timeout_terminal`` (the reference code's treatment) stores ``done = 1``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from morlnav.agents import replay as rb
from morlnav.agents.base import Agent, AgentSettings, first_env_state, max_updates_per_step
from morlnav.sim import core
from morlnav.sim.episode import EpisodeStats, add_step, start_stats
from morlnav.sim.params import EnvParams
from morlnav.sim.rewards import N_OBJECTIVES


class RunState(NamedTuple):
    """A seed's training state between steps."""

    agent: Any  # its ``episode_state`` fields per environment
    replay: rb.Replay
    env_state: core.EnvState  # per environment
    obs: jax.Array  # per environment
    key: jax.Array
    total_steps: jax.Array  # () int32, transitions collected by this seed (all its environments)
    episodes: jax.Array  # () int32, completed episodes (pending ones included)


class LossSums(NamedTuple):
    """The losses of the current episode's updates (per environment)."""

    critic_sum: jax.Array
    critic_n: jax.Array
    actor_sum: jax.Array
    actor_n: jax.Array


class EpisodeRecord(NamedTuple):
    """The record of an episode that ended (meaningful where ``valid``)."""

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


class TrainCarry(NamedTuple):
    """A seed's whole training state; the order of its fields is the order of a checkpoint's arrays."""

    run: RunState
    stats: EpisodeStats  # of each environment's episode in progress (raw reward units)
    losses: LossSums
    pending: EpisodeRecord | None = None  # E > 1: episodes that ended past the target, one slot per environment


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
    """What the simulator returned for one step (per environment)."""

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
    n_updates: jax.Array  # () int32, gradient updates due this step
    batches: rb.Batch  # (max updates per step, batch) sampled transitions
    update_keys: jax.Array  # (max updates per step,) keys
    sim: SimStep
    keys: StepKeys


class Envs(NamedTuple):
    """The ``n`` environments of one seed: how per-environment functions and keys are laid out.

    One environment has no axis of its own: its functions run unbatched and its keys are
    the step's keys themselves, so ``n = 1`` is bit for bit the single-environment loop.
    """

    n: int

    def map(self, f):
        return f if self.n == 1 else jax.vmap(f)

    def keys(self, key):
        return key if self.n == 1 else jax.random.split(key, self.n)

    def flat(self, x):
        """``x`` with an environment axis, also when there is none (``n = 1``)."""
        return jnp.reshape(x, (self.n,) + jnp.shape(x)[(0 if self.n == 1 else 1):])


def no_losses() -> LossSums:
    z = jnp.float32(0.0)
    return LossSums(z, z, z, z)


def select(pred, new, old):
    """``new`` where ``pred``, else ``old``, leaf by leaf."""
    return jax.tree.map(lambda a, b: jnp.where(pred, a, b), new, old)


def select_envs(finished, new, old):
    """Per environment (leading axis of ``finished``), ``new`` where it finished."""
    def pick(a, b):
        return jnp.where(jnp.reshape(finished, finished.shape + (1,) * (a.ndim - finished.ndim)), a, b)

    return jax.tree.map(pick, new, old)


def episode_fields(agent: Agent, state) -> dict:
    return {f: getattr(state, f) for f in agent.episode_state}


def env_view(agent: Agent, envs: Envs, state):
    """The agent's state as its first environment sees it (its ``episode_state`` fields unbatched)."""
    return state if envs.n == 1 else first_env_state(agent, state)


def over_envs(agent: Agent, envs: Envs, fn, state, *per_env, shared_fields: bool = False):
    """``fn(state_e, *args_e) -> (outputs, state_e)`` in every environment, the shared state's
    ``episode_state`` fields taken (one per environment, or the same for all where
    ``shared_fields``) and returned per environment."""
    if envs.n == 1:
        return fn(state, *per_env)

    def one(own, *args):
        out, new = fn(state._replace(**own) if own else state, *args)
        return out, episode_fields(agent, new)

    in_axes = (None if shared_fields else 0,) + (0,) * len(per_env)
    out, own = jax.vmap(one, in_axes=in_axes)(episode_fields(agent, state), *per_env)
    return out, (state._replace(**own) if own else state)


def blank_records(n: int) -> EpisodeRecord:
    """``n`` invalid records (the empty ``pending`` slots)."""
    f, i = jnp.zeros(n, jnp.float32), jnp.zeros(n, jnp.int32)
    vec = jnp.zeros((n, N_OBJECTIVES), jnp.float32)
    return EpisodeRecord(valid=jnp.zeros(n, bool), episode=i, reward=f, outcome=i, steps=i, total_steps=i,
                         sim_seconds=f, replay_size=i, critic_loss=f, actor_loss=f, components=vec,
                         path_length=f, min_clearance=f, weights=vec)


def init_carry(agent: Agent, cfg: AgentSettings, params: EnvParams, seed, num_envs: int = 1) -> TrainCarry:
    """A seed's starting point: fresh agent, empty buffer, every environment's first episode reset
    (with ``E > 1`` each environment draws its own exploration state: its own first preference)."""
    envs = Envs(num_envs)
    key = jax.random.PRNGKey(seed)
    k_agent, k_reset, k_loop = jax.random.split(key, 3)
    obs, env_state = envs.map(lambda k: core.reset(k, params))(envs.keys(k_reset))
    agent_state = agent.init(k_agent)
    if envs.n > 1:
        _, agent_state = over_envs(agent, envs, lambda s, k: (None, agent.episode_start(s, k)), agent_state,
                                   envs.keys(jax.random.fold_in(k_agent, 1)), shared_fields=True)
    run = RunState(
        agent=agent_state,
        replay=rb.init(cfg.buffer_size, params.observation_size + agent.critic_extra, agent.stored_action_dim,
                       preference=agent.stores_preference),
        env_state=env_state, obs=obs, key=k_loop,
        total_steps=jnp.int32(0), episodes=jnp.int32(0),
    )
    per_env = envs.map(lambda _: (start_stats(), no_losses()))(jnp.zeros(envs.n))
    stats, losses = per_env if envs.n > 1 else (start_stats(), no_losses())
    return TrainCarry(run, stats, losses, blank_records(envs.n) if envs.n > 1 else None)


def freeze(active, new: TrainCarry, old: TrainCarry) -> TrainCarry:
    """A seed past its target keeps its carry exactly: one select over all of it but the
    replay buffer (a select there would copy the buffer every step; :func:`act` writes a
    frozen seed's old rows back instead)."""
    def without_replay(tc):
        return tc._replace(run=tc.run._replace(replay=None))

    kept = select(active, without_replay(new), without_replay(old))
    return kept._replace(run=kept.run._replace(replay=new.run.replay))


def updates_due(cfg: AgentSettings, before, after, replay_size):
    """Updates due for the transitions ``before+1 .. after``: ``gradient_steps`` per multiple of
    ``train_every`` past ``warmup_steps`` (none until the replay holds a batch)."""
    start = jnp.maximum(before, cfg.warmup_steps)
    rounds = jnp.where(after > cfg.warmup_steps, after // cfg.train_every - start // cfg.train_every, 0)
    return jnp.where(replay_size >= cfg.batch_size, rounds * cfg.gradient_steps, 0).astype(jnp.int32)


def stored_obs(agent: Agent, envs: Envs, params: EnvParams, obs, env_state):
    """The observations as the replay stores them: with a privileged critic's extra inputs
    (``agent.critic_extra``: the movers as ``env_state`` has them) appended."""
    if not agent.critic_extra:
        return obs
    return jnp.concatenate([obs, envs.map(lambda s: core.mover_features(params, s))(env_state)], axis=-1)


def sample(cfg: AgentSettings, envs: Envs, replay: rb.Replay, key) -> rb.Batch:
    """A batch for one update: one-step transitions, or n-step ones where the agent has
    ``n_step > 1`` (a step of ``E`` environments writes ``E`` consecutive rows)."""
    n = getattr(cfg, "n_step", 1)
    if n == 1:
        return rb.sample(key, replay, cfg.batch_size)
    chain = getattr(cfg, "n_step_preferences", "all") == "matched"  # truncated per preference in the update
    return rb.sample_n_step(key, replay, cfg.batch_size, n, cfg.gamma, stride=envs.n, chain=chain)


def act(agent: Agent, cfg: AgentSettings, envs: Envs, params: EnvParams, timeout_terminal: bool, tc: TrainCarry,
        target_episodes) -> Acted:
    """Act in every environment, step them, store the transitions; count the updates due."""
    run = tc.run
    active = run.episodes < target_episodes
    keys = StepKeys(*jax.random.split(run.key, 6))
    warm = run.total_steps < cfg.warmup_steps
    rand_env, rand_stored = envs.map(agent.random_action)(envs.keys(keys.random_action))

    def explore(state, obs, key):
        env_a, stored, state = agent.explore(state, obs, key, run.total_steps)
        return (env_a, stored), state

    (expl_env, expl_stored), agent_state = over_envs(agent, envs, explore, run.agent, run.obs,
                                                     envs.keys(keys.act))
    env_action = jnp.where(warm, rand_env, expl_env)
    sim = SimStep(*envs.map(lambda k, s, a: core.step(k, s, a, params))(envs.keys(keys.env), run.env_state,
                                                                          env_action))
    done = sim.terminated | sim.truncated if timeout_terminal else sim.terminated
    t = Transition(stored_obs(agent, envs, params, run.obs, run.env_state), jnp.where(warm, rand_stored, expl_stored),
                   sim.info["reward_components"], stored_obs(agent, envs, params, sim.obs, sim.env_state),
                   done.astype(jnp.float32))
    preference = None  # the episodes' preferences, where the replay keeps them
    if agent.stores_preference:
        preference, _ = over_envs(agent, envs, lambda s: (agent.preference(s), s), run.agent)
    add = rb.add if envs.n == 1 else rb.add_many
    replay = add(run.replay, *t, active=active, preference=preference)
    total_steps = run.total_steps + envs.n * active.astype(jnp.int32)
    n_updates = jnp.where(active, updates_due(cfg, run.total_steps, total_steps, replay.size), 0)
    most = max_updates_per_step(cfg, envs.n)
    k_sample, k_update = jax.random.split(keys.update)
    batches = jax.vmap(lambda k: sample(cfg, envs, replay, k))(jax.random.split(k_sample, most))
    run = run._replace(agent=agent_state, replay=replay, total_steps=total_steps)
    return Acted(tc._replace(run=run), active, n_updates, batches, jax.random.split(k_update, most), sim, keys)


def run_updates(agent: Agent, envs: Envs, agent_state, batches, keys, n=None):
    """The updates of one seed's agent on the sampled ``batches``: all of them, or the first
    ``n`` (the others computed and dropped: a partial round is rare). ``(state, LossSums)``."""
    most = keys.shape[0]

    def one(carry, batch_key_i):
        state, losses = carry
        batch, k, i = batch_key_i
        new, m = agent.update(state, batch, k)
        applied = jnp.float32(1.0) if n is None else (i < n).astype(jnp.float32)
        if n is not None:
            new = select(i < n, new, state)
        actor = jnp.where(m["actor_updated"] > 0, m["actor_loss"], 0.0)
        return (new, LossSums(losses.critic_sum + applied * m["critic_loss"], losses.critic_n,
                              losses.actor_sum + applied * actor, losses.actor_n + applied * m["actor_updated"])), None

    learner = env_view(agent, envs, agent_state)  # update never reads the per-environment fields
    (learner, losses), _ = jax.lax.scan(one, (learner, no_losses()), (batches, keys, jnp.arange(most)))
    state = learner._replace(**episode_fields(agent, agent_state)) if envs.n > 1 and agent.episode_state else learner
    return state, losses._replace(critic_n=jnp.float32(most) if n is None else n.astype(jnp.float32))


def update_agents(agent: Agent, envs: Envs, agents, batches, keys, n_updates):
    """The updates of every seed (leading axis) that has some due: ``(agents, LossSums)``.

    No update runs during warm-up or between rounds. With one environment a per-update mask
    applies only while seeds disagree (at the end of a run, on different episode lengths),
    as the single-environment loop always did; with several it always applies (rounds can
    be partial), so that a seed's updates are computed by the same code whatever the other
    seeds do, and a resumed run stays bit for bit the one that never stopped.
    """
    most = keys.shape[1]

    def all_seeds(a):
        return jax.vmap(lambda s, b, k: run_updates(agent, envs, s, b, k))(a, batches, keys)

    def some_seeds(a):
        return jax.vmap(lambda s, b, k, n: run_updates(agent, envs, s, b, k, n))(a, batches, keys, n_updates)

    def no_seed(a):
        return a, jax.vmap(lambda _: no_losses())(n_updates)

    if envs.n > 1:
        return jax.lax.cond(jnp.any(n_updates > 0), some_seeds, no_seed, agents)
    return jax.lax.cond(jnp.all(n_updates == most), all_seeds,
                        lambda a: jax.lax.cond(jnp.any(n_updates > 0), some_seeds, no_seed, a), agents)


def episode_record(agent: Agent, envs: Envs, tc: TrainCarry, stats: EpisodeStats, losses: LossSums, sim: SimStep,
                   valid, number) -> EpisodeRecord:
    """The records of the episodes that ``sim`` ended (where ``valid``), numbered ``number``."""
    nan = jnp.float32(jnp.nan)
    run = tc.run
    if agent.preference is None:
        weights = jnp.full(jnp.shape(valid) + (N_OBJECTIVES,), jnp.nan, jnp.float32)
    else:
        weights, _ = over_envs(agent, envs, lambda s: (agent.preference(s), s), run.agent)
    every = jnp.ones_like(number)  # the seed's scalars, as every environment's
    return EpisodeRecord(
        valid=valid, episode=number.astype(jnp.int32), reward=stats.reward,
        outcome=sim.info["outcome"].astype(jnp.int32), steps=sim.env_state.steps.astype(jnp.int32),
        total_steps=every * run.total_steps, sim_seconds=sim.env_state.time, replay_size=every * run.replay.size,
        critic_loss=jnp.where(losses.critic_n > 0, losses.critic_sum / jnp.maximum(losses.critic_n, 1), nan),
        actor_loss=jnp.where(losses.actor_n > 0, losses.actor_sum / jnp.maximum(losses.actor_n, 1), nan),
        components=stats.components, path_length=stats.path_length, min_clearance=stats.min_clearance,
        weights=weights,
    )


def fresh_resets(envs: Envs, params: EnvParams, acted: Acted):
    """Every seed's environments reset from this step's keys, ``(obs, env_state)``, computed
    only when some environment of some seed finished: a real conditional outside the
    ``vmap`` (inside it would be a select, and every step would pay for the resets); where
    none did, the step's own states stand in (and are not used)."""
    ended = acted.active.reshape((-1,) + (1,) * (acted.sim.terminated.ndim - 1)) & (
        acted.sim.terminated | acted.sim.truncated)

    def fresh(_):
        return jax.vmap(lambda k: envs.map(lambda kk: core.reset(kk, params))(envs.keys(k)))(acted.keys.reset)

    return jax.lax.cond(jnp.any(ended), fresh, lambda _: (acted.sim.obs, acted.sim.env_state), None)


def reset_finished(agent: Agent, envs: Envs, finished, key, run: RunState, sim: SimStep, resets):
    """The next episode of every environment that finished: its fresh reset (``resets``),
    its exploration noise restarted (multi-objective: a new preference drawn). Returns
    ``(agent_state, env_state, obs)``."""
    obs_r, state_r = resets
    env_state, obs = select_envs(finished, state_r, sim.env_state), select_envs(finished, obs_r, sim.obs)

    def restart(state, k, f):
        return None, select(f, agent.episode_start(state, jax.random.fold_in(k, 1)), state)

    _, agent_state = over_envs(agent, envs, restart, run.agent, envs.keys(key), finished)
    return agent_state, env_state, obs


def end_step(agent: Agent, envs: Envs, before: TrainCarry, acted: Acted, update_losses: LossSums, resets,
             target_episodes):
    """Accumulate the episodes, emit the records of those that ended, reset; freeze a finished seed."""
    tc, sim, keys = acted.carry, acted.sim, acted.keys
    run = tc.run
    stats = envs.map(add_step)(tc.stats, sim.reward, sim.info, run.env_state.pos, sim.env_state.pos)
    losses = jax.tree.map(jnp.add, tc.losses, update_losses)
    finished = acted.active & (sim.terminated | sim.truncated)
    ended = envs.flat(finished).astype(jnp.int32)
    number = jnp.reshape(run.episodes + jnp.cumsum(ended), jnp.shape(finished))
    counted = finished & (number <= target_episodes)
    record = episode_record(agent, envs, tc, stats, losses, sim, counted, number)
    pending = None
    if envs.n > 1:  # ended past the target: held for the next chunk
        late = finished & ~counted
        pending = select_envs(late, record._replace(valid=late), tc.pending)
    agent_state, env_state, obs = reset_finished(agent, envs, finished, keys.reset, run, sim, resets)
    run = run._replace(agent=agent_state, env_state=env_state, obs=obs, key=keys.next,
                       episodes=run.episodes + jnp.sum(ended))
    new = TrainCarry(run, select_envs(finished, envs.map(lambda _: start_stats())(finished), stats),
                     select_envs(finished, envs.map(lambda _: no_losses())(finished), losses), pending)
    return freeze(acted.active, new, before), record


def flush_pending(tc: TrainCarry, target_episodes):
    """Emit the pending records the target now allows: ``(carry, records)``."""
    due = tc.pending.valid & (tc.pending.episode <= target_episodes)
    return tc._replace(pending=tc.pending._replace(valid=tc.pending.valid & ~due)), tc.pending._replace(valid=due)


def make_step(agent: Agent, cfg: AgentSettings, params: EnvParams, timeout_terminal: bool = False,
              num_envs: int = 1):
    """``step(carries, target_episodes) -> (carries, records)`` over a leading seed axis (pure)."""
    envs = Envs(num_envs)

    def step(tcs: TrainCarry, target_episodes):
        acted = jax.vmap(lambda tc: act(agent, cfg, envs, params, timeout_terminal, tc, target_episodes))(tcs)
        agents, losses = update_agents(agent, envs, acted.carry.run.agent, acted.batches, acted.update_keys,
                                       acted.n_updates)
        acted = acted._replace(carry=acted.carry._replace(run=acted.carry.run._replace(agent=agents)))
        resets = fresh_resets(envs, params, acted)
        return jax.vmap(lambda b, a, u, r: end_step(agent, envs, b, a, u, r, target_episodes))(tcs, acted, losses,
                                                                                            resets)

    return step


def make_chunk(agent: Agent, cfg: AgentSettings, params: EnvParams, chunk_steps: int, timeout_terminal: bool = False,
               num_envs: int = 1):
    """``chunk(carries, target_episodes) -> (carries, records)`` over a leading seed axis,
    jitted, the carries donated (the replay buffers are updated in place). ``records`` have
    the axes ``(seeds, steps, environments)``; with ``E > 1`` the first step holds the
    pending records the target allowed (:func:`flush_pending`)."""
    step = make_step(agent, cfg, params, timeout_terminal, num_envs)

    def chunk(tcs, target_episodes):
        flushed = None
        if num_envs > 1:
            tcs, flushed = jax.vmap(lambda tc: flush_pending(tc, target_episodes))(tcs)
        tcs, records = jax.lax.scan(lambda c, _: step(c, target_episodes), tcs, None, length=chunk_steps)
        records = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), records)  # (seeds, steps, ...)
        if num_envs == 1:
            return tcs, jax.tree.map(lambda x: x[:, :, None], records)
        return tcs, jax.tree.map(lambda f, x: jnp.concatenate([f[:, None], x], axis=1), flushed, records)

    return jax.jit(chunk, donate_argnums=0)
