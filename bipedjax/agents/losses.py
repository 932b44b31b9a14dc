"""The learners' losses as pure functions (Brax's `losses.py`): the critic's TD target, the critic
loss, the actor loss. DDPG, TD3 and td3c51 differ only in the options of `make_losses`, as
FastTD3's flags make DDPG TD3 with its flags off:

  critics        1 (DDPG) or 2 twins (TD3): the critic ensemble is an output axis of
                 `q_values`, (..., critics); the target takes their minimum (clipped double-Q)
  smoothing      TD3's target policy smoothing: clip(mu'(s') + clip(N(0, sigma), -c, c), -1, 1)
  distributional td3c51's critic: logits over `num_atoms` atoms z_j on [v_min, v_max], Q = sum_j
                 softmax(logits)_j z_j, a C51 target (Bellemare et al. 2017) and a cross-entropy
  target bound   the TD target clipped to `agent.critic_target_range` from an agent step on
  mirror loss    the actor symmetry loss of `agent.actor_mirror_loss`

With N transitions of a minibatch, the paper's Table 1, line 10 (Eq. 7) and line 11 (Eq. 8):

  critic:  y_i = r_i + gamma (1 - d_i) min_k Q'_k(s'_i, a'_i),  a'_i = mu'(s'_i) (smoothed for TD3)
           L_Q = 1/N sum_i (y_i - Q(s_i, a_i))^2 + lambda_Q / 2 sum W_Q^2   (each critic alike)
  actor:   L_mu = -1/N sum_i Q_1(s_i, mu(s_i)) + lambda_mu / 2 sum W_mu^2 (+ w mirror error)

d_i is 1 only for a termination (a fall): a time-limit truncation is bootstrapped, since the
replay stores the env's true last observation as s'_i (`bipedjax.agents.replay`). The L2 terms
are explicit loss terms over the weight matrices (not biases), lambda / 2 sum W^2, as MATLAB's
L2RegularizationFactor (critic 2e-4, actor 1e-5), so their gradient goes through the clipping and
Adam with the rest; not optax.adamw's decoupled decay.

td3c51 (FastTD3's `DistributionalQNetwork`): of the two target critics, per transition, the
distribution of the one with the smaller expected value is projected onto the atoms after the
Bellman shift (`categorical_projection`); FastTD3 projects both and keeps the smaller projected
value, here the choice is made on the unprojected expectations (they differ only where clipping
to [v_min, v_max] reorders the two).
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Optional, Tuple

import jax
import jax.numpy as jnp

from bipedjax.agents.networks import l2_penalty, make_networks
from bipedjax.agents.normalizer import ObsStats
from bipedjax.agents.optimizers import Clock
from bipedjax.agents.replay import Transition


class Mirror(NamedTuple):
    """The task's left-right mirror image of observations and of actions, (..., obs_dim) and
    (..., action_dim): what `agent.actor_mirror_loss` holds the actor to. The task hands it to the
    learner (`bipedjax.agents.biped.biped_learner`), which knows nothing of the robot."""

    obs: Callable[[jax.Array], jax.Array]
    action: Callable[[jax.Array], jax.Array]


class CriticStats(NamedTuple):
    """What a critic loss reports besides its value (means over the minibatch)."""

    td_loss: jax.Array  # the mean squared TD error, or C51's cross-entropy
    q_mean: jax.Array  # Q(s, a) of the online critic
    target_mean: jax.Array  # the TD target's (expected) value


class Losses(NamedTuple):
    """A learner's networks and pure loss functions (`make_losses`)."""

    actor: object  # the flax actor module
    critic: object  # the flax critic module (one critic; the twins are stacked parameters)
    num_critics: int
    act: Callable  # (actor_params, obs) -> action, on observations as the networks see them
    q_value: Callable  # (critic_params of one critic, obs, action) -> (...,) expected value
    q_values: Callable  # (critic_params, obs, action) -> (..., num_critics)
    target: Callable  # (state, batch, key) -> ((N,) or (N, atoms) target, mean |Q'_1 - Q'_2| or None)
    critic_loss: Callable  # (one critic's params, target, batch) -> (loss, CriticStats)
    actor_loss: Callable  # (actor_params, one critic's params, batch, obs_stats) -> (loss, (pg_loss, [mirror]))


def categorical_projection(probs: jax.Array, reward: jax.Array, discount: jax.Array,
                           support: jax.Array) -> jax.Array:
    """Project the shifted distribution sum_i probs_i delta(r + discount z_i) onto the atoms.

    probs (N, A), reward and discount (N,), support (A,) evenly spaced. Each shifted atom, clipped
    to [v_min, v_max] and at fractional position b = (Tz - v_min) / dz, gives its mass to the atoms
    floor(b) and floor(b) + 1 in proportion 1 - |b - j| (all of it to floor(b) when b is an
    integer): C51's l/u projection, as two scatter-adds (an (N, A, A) product of the same weights
    measured 8x slower here at N 256, A 101).
    """
    n, num_atoms = probs.shape
    v_min, v_max = support[0], support[-1]
    delta = (v_max - v_min) / (num_atoms - 1)
    shifted = jnp.clip(reward[:, None] + discount[:, None] * support[None, :], v_min, v_max)  # (N, A)
    position = (shifted - v_min) / delta  # (N, A) in [0, A - 1]
    lower = jnp.clip(jnp.floor(position), 0, num_atoms - 1)
    upper_share = position - lower  # (N, A): what goes to the atom above
    lower = lower.astype(jnp.int32)
    upper = jnp.minimum(lower + 1, num_atoms - 1)
    rows = jnp.broadcast_to(jnp.arange(n)[:, None], (n, num_atoms))
    projected = jnp.zeros_like(probs).at[rows, lower].add(probs * (1.0 - upper_share))
    return projected.at[rows, upper].add(probs * upper_share)


def first_critic(critic_params, num_critics: int):
    """Critic 1's parameters (the actor's critic) out of the stacked twins."""
    return critic_params if num_critics == 1 else jax.tree.map(lambda x: x[0], critic_params)


def make_losses(agent, action_size: int, clock: Optional[Clock] = None, mirror: Optional[Mirror] = None) -> Losses:
    """The losses of `agent.algo` (an `AgentConfig`) for actions of `action_size`. `clock` turns
    the critic's update count into agent steps, for the TD target's bound (none: the bound can
    only apply from the first update); `mirror`: the task's mirror maps, which
    `agent.actor_mirror_loss` needs."""
    distributional = agent.algo == "td3c51"
    twins = agent.algo != "ddpg"  # TD3's twin critics, smoothing and delay; DDPG is TD3 with them off
    num_critics = 2 if twins else 1
    support = (jnp.linspace(agent.v_min, agent.v_max, agent.num_atoms, dtype=jnp.float32)  # (A,)
               if distributional else None)
    actor, critic = make_networks(agent, action_size, critic_outputs=agent.num_atoms if distributional else None)
    bound = agent.critic_target_range if not distributional else ()
    if agent.actor_mirror_loss > 0 and mirror is None:
        raise ValueError("agent.actor_mirror_loss needs the task's mirror maps: build the learner with "
                         "make_learner(..., mirror=Mirror(...)), as bipedjax.agents.biped.biped_learner does")

    def act(actor_params, obs):
        return actor.apply(actor_params, obs)

    def q_value(critic_params, obs, action):
        out = critic.apply(critic_params, obs, action)
        return out if support is None else jax.nn.softmax(out) @ support

    def stacked(fn, critic_params, obs, action):
        """fn of every critic, the critics along the last axis."""
        if num_critics == 1:
            return fn(critic_params, obs, action)[..., None]
        return jnp.moveaxis(jax.vmap(fn, in_axes=(0, None, None))(critic_params, obs, action), 0, -1)

    def q_values(critic_params, obs, action):
        return stacked(q_value, critic_params, obs, action)

    def target_action(target_actor_params, next_obs, key):
        action = act(target_actor_params, next_obs)
        if not twins:
            return action
        noise = jnp.clip(agent.target_noise * jax.random.normal(key, action.shape, action.dtype),
                         -agent.target_noise_clip, agent.target_noise_clip)
        return jnp.clip(action + noise, -1.0, 1.0)

    def bounded(target, updates):
        """The TD target within `critic_target_range` once the run has taken
        `critic_target_range_from` agent steps (`updates` critic updates say where it is)."""
        if not bound:
            return target
        start = agent.critic_target_range_from
        clipped = jnp.clip(target, *bound)
        if start == 0 or (clock is not None and start <= clock.warmup):
            return clipped  # from the first update
        if clock is None:
            raise ValueError("agent.critic_target_range_from needs the learner's agent-step clock (make_learner(clock=...))")
        return jnp.where(clock.agent_steps(updates) >= start, clipped, target)

    def target(state, batch: Transition, key):
        """The critics' common TD target (N,) (td3c51: the target distribution (N, A)) and, with
        twins, their mean |Q'_1 - Q'_2| (how much the minimum takes off)."""
        next_action = target_action(state.target_actor_params, batch.next_obs, key)
        discount = agent.discount * (1.0 - batch.done)
        if distributional:
            logits = jax.vmap(critic.apply, in_axes=(0, None, None))(state.target_critic_params, batch.next_obs,
                                                                     next_action)  # (2, N, A)
            probs = jax.nn.softmax(logits)
            values = probs @ support  # (2, N)
            smaller = jnp.where((values[0] <= values[1])[:, None], probs[0], probs[1])  # (N, A)
            return (categorical_projection(smaller, batch.reward, discount, support),
                    jnp.mean(jnp.abs(values[0] - values[1])))
        next_q = q_values(state.target_critic_params, batch.next_obs, next_action)  # (N, critics)
        smallest = next_q[..., 0] if num_critics == 1 else jnp.min(next_q, axis=-1)
        y = bounded(batch.reward + discount * smallest, state.updates)  # (N,)
        return y, (jnp.mean(jnp.abs(next_q[..., 0] - next_q[..., 1])) if twins else None)

    def critic_loss(critic_params, target, batch: Transition) -> Tuple[jax.Array, CriticStats]:
        if distributional:
            logits = critic.apply(critic_params, batch.obs, batch.action)  # (N, A)
            fit = -jnp.mean(jnp.sum(target * jax.nn.log_softmax(logits), axis=-1))
            q, expected_target = jax.nn.softmax(logits) @ support, target @ support
        else:
            q = q_value(critic_params, batch.obs, batch.action)  # (N,)
            fit, expected_target = jnp.mean(jnp.square(target - q)), target
        loss = fit + 0.5 * agent.critic_l2 * l2_penalty(critic_params)
        return loss, CriticStats(td_loss=fit, q_mean=jnp.mean(q), target_mean=jnp.mean(expected_target))

    def mirror_error(actor_params, obs, action, obs_stats: Optional[ObsStats]):
        """mean |mu(mirror(s)) - mirror(mu(s))|^2 over observations as the actor sees them (raw, or
        normalized by `obs_stats`: then the mirror image is that of the raw observation each stands
        for, normalized alike; the mirror maps are maps of raw observations)."""
        mirrored = mirror.obs(obs) if obs_stats is None else obs_stats.normalize(mirror.obs(obs_stats.denormalize(obs)))
        return jnp.mean(jnp.sum(jnp.square(act(actor_params, mirrored) - mirror.action(action)), axis=-1))

    def actor_loss(actor_params, critic_params, batch: Transition, obs_stats: Optional[ObsStats] = None):
        """-mean Q_1(s, mu(s)) (+ L2, + the mirror loss) on a minibatch as the networks see it;
        `obs_stats`: the statistics it was normalized with (for the mirror loss), else None."""
        action = act(actor_params, batch.obs)
        pg_loss = -jnp.mean(q_value(critic_params, batch.obs, action))
        loss = pg_loss + 0.5 * agent.actor_l2 * l2_penalty(actor_params)
        if agent.actor_mirror_loss > 0:
            error = mirror_error(actor_params, batch.obs, action, obs_stats)
            return loss + agent.actor_mirror_loss * error, (pg_loss, error)
        return loss, (pg_loss,)

    return Losses(actor=actor, critic=critic, num_critics=num_critics, act=act, q_value=q_value, q_values=q_values,
                  target=target, critic_loss=critic_loss, actor_loss=actor_loss)
