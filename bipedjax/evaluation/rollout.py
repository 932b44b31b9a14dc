"""Rollouts of a deterministic policy, recorded step by step: batched on MJX or one episode at a
time in MuJoCo's C engine, into the same `Rollout` of numpy arrays whichever engine ran them.

Episode i of a rollout starts from keys[i] (`Task.draw_episode`, the same on both engines), so it
meets the same physics parameters and initial pose on MJX and in the C engine; `param_scale`
({kind: factor}, kinds of `randomize.SCALABLE_KINDS`) multiplies the drawn physics factors, to
test conditions not seen in training. An episode runs to its first termination or truncation
(the time limit Tf); the arrays cover the full length and `Rollout.length` says which steps
belong to the episode.

`MjxRollout(env, apply)` traces and compiles the MJX rollout once; calling it again with other
actor parameters of the same shapes and as many keys runs the same compiled program, so a
training run can evaluate its actor every so often without compiling again. `rollout_mjx` and
`rollout_mujoco` are the one-call forms for a loaded policy (evaluate.py, the benchmarks).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import jax
import jax.numpy as jnp
import numpy as np

from bipedjax.config import Config
from bipedjax.envs.env import BipedEnv
from bipedjax.envs.gym import BipedGymEnv
from bipedjax.envs.randomize import SCALABLE_KINDS, PhysicsParams, scale_params
from bipedjax.envs.robot import leg_geometry, sole_heights
from bipedjax.envs.task import Task

PolicyFn = Callable[[Any], Any]
"""A deterministic policy: obs (29,) or (N, 29) -> actions in [-1, 1]; `checkpoint.Policy` also
has `apply(params, obs)` and `params`, which the MJX rollout traces."""


# ----------------------------------------------------------------------------------------------
# Recorded rollouts
# ----------------------------------------------------------------------------------------------
@dataclasses.dataclass
class Rollout:
    """Recorded episodes, numpy, episode-major. Index 0 of the (T+1)-long arrays is the reset.

    Steps at and after an episode's end (its first termination or truncation) are recorded
    but not counted: `length[e]` is the number of steps of episode e.
    """

    qpos: np.ndarray  # (E, T+1, nq) torso position (0:3), quaternion (3:7), joints
    qvel: np.ndarray  # (E, T+1, nv)
    torque: np.ndarray  # (E, T, 6) joint torques during step t, N m, action order
    joint_vel: np.ndarray  # (E, T+1, 6) joint velocities, rad/s, action order
    reward: np.ndarray  # (E, T)
    terminated: np.ndarray  # (E, T) bool
    truncated: np.ndarray  # (E, T) bool
    nonfinite: np.ndarray  # (E, T) bool, the physics blew up
    foot_pos: np.ndarray  # (E, T, 2, 3) foot box centres after step t (right, left)
    sole_height: np.ndarray  # (E, T, 2) lowest point of each foot box above the floor, m
    mass: np.ndarray  # (E,) the robot's total mass, kg
    leg_length: np.ndarray  # (E,) thigh + shank, m
    params: List[Dict[str, float]]  # per episode: the physics factors
    dt: float  # control period Ts, s
    episode_steps: int  # steps of a full episode (Tf / Ts)

    @property
    def num_episodes(self) -> int:
        return int(self.reward.shape[0])

    @property
    def length(self) -> np.ndarray:
        """(E,) steps in each episode: up to and including its first termination or truncation."""
        ended = self.terminated | self.truncated
        first = np.where(ended.any(1), ended.argmax(1) + 1, ended.shape[1])
        return first.astype(int)

    @property
    def mask(self) -> np.ndarray:
        """(E, T) True on the steps that belong to the episode."""
        return np.arange(self.reward.shape[1])[None, :] < self.length[:, None]

    @property
    def fell(self) -> np.ndarray:
        """(E,) terminated before the time limit (a fall, stray, tip or blow-up)."""
        return (self.terminated & self.mask).any(1)


def physics_params(factors: Dict[str, float]) -> PhysicsParams:
    """One episode's physics factors (an entry of `Rollout.params`) as the task's `PhysicsParams`."""
    return PhysicsParams(**{k: jnp.asarray(v, jnp.float32) for k, v in factors.items()})


def episode_physics(task: Task, params_list: Sequence[Dict[str, float]]) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per episode: (total mass, leg length thigh + shank, foot box half-sizes) under its physics
    parameters."""
    foot = task.nominal.foot_geoms[0]
    masses, legs, feet = [], [], []
    for factors in params_list:
        params = physics_params(factors)
        fields = task.physics_fields(params)
        masses.append(float(np.asarray(fields["body_mass"]).sum()))
        leg = leg_geometry(task.nominal, params)
        legs.append(float(leg.thigh + leg.shank))
        feet.append(np.asarray(fields["geom_size"])[foot])
    return np.asarray(masses), np.asarray(legs), np.stack(feet)


def _params_dicts(params: PhysicsParams, episodes: int) -> List[Dict[str, float]]:
    names = [f.name for f in dataclasses.fields(params)]
    return [{k: float(np.asarray(getattr(params, k))[e]) for k in names} for e in range(episodes)]


def _make_rollout(task: Task, qpos0, qvel0, rec: Dict[str, np.ndarray], params: List[Dict[str, float]]) -> Rollout:
    """The Rollout of recorded steps `rec` ({name: (E, T, ...)}) after the resets (qpos0, qvel0)."""
    joints = task.layout.joint_qvel
    mass, leg, foot_half = episode_physics(task, params)
    qpos = np.concatenate([np.asarray(qpos0)[:, None], rec["qpos"]], 1).astype(np.float64)
    qvel = np.concatenate([np.asarray(qvel0)[:, None], rec["qvel"]], 1).astype(np.float64)
    sole = sole_heights(np.asarray(rec["foot_pos"]), np.asarray(rec["foot_mat"]), foot_half[:, None, None, :])
    env_cfg = task.config.env
    return Rollout(
        qpos=qpos, qvel=qvel, torque=rec["torque"].astype(np.float64), joint_vel=qvel[..., joints],
        reward=rec["reward"].astype(np.float64), terminated=rec["terminated"] > 0.5,
        truncated=rec["truncated"] > 0.5, nonfinite=rec["nonfinite"] > 0.5,
        foot_pos=rec["foot_pos"].astype(np.float64), sole_height=sole, mass=mass, leg_length=leg,
        params=params, dt=env_cfg.control_dt, episode_steps=env_cfg.episode_steps)


# ----------------------------------------------------------------------------------------------
# MJX: all episodes at once
# ----------------------------------------------------------------------------------------------
class MjxRollout:
    """The batched MJX rollout of an env and an actor `apply(actor_params, obs) -> action`, jitted
    once: every call with actor parameters of the same shapes and as many keys reuses the
    compiled program (`self.program`).

    All episodes step together, the vmapped env in a jitted while loop that records every step
    and stops when every episode has ended, or at the full length. The env must be built with
    `auto_reset=False` (a training env would start a new episode in the state the episode ended
    in). The physics scales ({kind: factor} of `SCALABLE_KINDS`; default `param_scale`) are an
    input of the program, so one compiled rollout serves every scale.
    """

    def __init__(self, env: BipedEnv, apply: Callable[[Any, jax.Array], jax.Array],
                 param_scale: Optional[Dict[str, float]] = None):
        if env.auto_reset:
            raise ValueError("MjxRollout records whole episodes: build its env with BipedEnv(config, auto_reset=False)")
        self.env = env
        self.param_scale = dict(param_scale or {})
        steps = env.episode_steps
        joints = env.task.layout.joint_qvel
        feet = env.task.nominal.foot_geoms

        def record_of(state):
            d = state.pipeline_state
            return {
                "qpos": d.qpos, "qvel": d.qvel, "torque": d.qfrc_actuator[:, joints],  # (E, ...)
                "reward": state.reward, "terminated": state.done, "truncated": state.truncation,
                "nonfinite": state.metrics["env/nonfinite_resets"],
                "foot_pos": d.geom_xpos[:, feet], "foot_mat": d.geom_xmat[:, feet].reshape(-1, 2, 9),
            }

        def run(actor_params, keys, scale):
            first = jax.vmap(env.reset)(keys)
            first = first.replace(info={**first.info, "params": scale_params(first.info["params"], scale)})
            shapes = jax.eval_shape(record_of, first)
            records = jax.tree.map(lambda x: jnp.zeros((steps,) + x.shape, x.dtype), shapes)  # (T, E, ...)

            def running(carry):
                t, _, ended, _ = carry
                return (t < steps) & ~jnp.all(ended)

            def step_and_record(carry):
                t, state, ended, records = carry
                state = jax.vmap(env.step)(state, apply(actor_params, state.obs))
                records = jax.tree.map(lambda buf, x: buf.at[t].set(x), records, record_of(state))
                ended = ended | (state.done > 0) | (state.truncation > 0)
                return t + 1, state, ended, records

            carry = (jnp.zeros((), jnp.int32), first, jnp.zeros(keys.shape[0], bool), records)
            records = jax.lax.while_loop(running, step_and_record, carry)[3]
            return first.pipeline_state.qpos, first.pipeline_state.qvel, first.info["params"], records

        self.program = jax.jit(run)

    def __call__(self, actor_params, keys: jax.Array, param_scale: Optional[Dict[str, float]] = None) -> Rollout:
        scale = {**dict.fromkeys(SCALABLE_KINDS, 1.0), **(self.param_scale if param_scale is None else param_scale)}
        scale_params(PhysicsParams.nominal(), scale)  # refuses unknown kinds and bad factors here, on the host
        scale = {kind: jnp.float32(factor) for kind, factor in scale.items()}
        qpos0, qvel0, params, rec = jax.device_get(self.program(actor_params, keys, scale))
        rec = {k: np.swapaxes(np.asarray(v), 0, 1) for k, v in rec.items()}  # (E, T, ...); unwritten steps 0
        return _make_rollout(self.env.task, qpos0, qvel0, rec, _params_dicts(params, keys.shape[0]))


def rollout_mjx(env: BipedEnv, policy: PolicyFn, keys: jax.Array,
                param_scale: Optional[Dict[str, float]] = None) -> Rollout:
    """One episode per key, all at once on MJX (`MjxRollout`). A policy with `apply` and
    `params` (`checkpoint.Policy`) is traced as apply(params, obs), any other as policy(obs)."""
    apply = getattr(policy, "apply", None)
    if apply is None:
        return MjxRollout(env, lambda _, obs: policy(obs), param_scale)(None, keys)
    return MjxRollout(env, apply, param_scale)(policy.params, keys)


# ----------------------------------------------------------------------------------------------
# MuJoCo C: one episode at a time
# ----------------------------------------------------------------------------------------------
_C_RECORDS = ("qpos", "qvel", "torque", "reward", "terminated", "truncated", "nonfinite", "foot_pos", "foot_mat")
_C_FLAGS = ("reward", "terminated", "truncated", "nonfinite")  # padded with zeros after the episode's end


def rollout_mujoco(config: Config, env: BipedEnv, policy: PolicyFn, keys: jax.Array,
                   param_scale: Optional[Dict[str, float]] = None) -> Rollout:
    """One episode per key in the Gymnasium C-engine env (`bipedjax.envs.gym`), one after the other,
    with the same draws as `rollout_mjx` for the same keys. `env` is the MJX env of `config`,
    whose task and episode length it shares; `policy(obs)` acts on one observation."""
    gym_env = BipedGymEnv(config)
    steps = env.episode_steps
    joints = env.task.layout.joint_qvel
    feet = env.task.nominal.foot_geoms
    recs = {k: [] for k in _C_RECORDS}
    qpos0, qvel0, params = [], [], []
    for key in keys:
        obs, info = gym_env.reset(options={"key": key, "param_scale": param_scale or {}})
        d = gym_env.data
        qpos0.append(d.qpos.copy())
        qvel0.append(d.qvel.copy())
        params.append(info["params"])
        ep = {k: [] for k in _C_RECORDS}
        for _ in range(steps):
            obs, reward, terminated, truncated, info = gym_env.step(np.asarray(policy(obs)))
            for k, v in (("qpos", d.qpos), ("qvel", d.qvel), ("torque", d.qfrc_actuator[joints]),
                         ("reward", reward), ("terminated", terminated), ("truncated", truncated),
                         ("nonfinite", info["nonfinite"]), ("foot_pos", d.geom_xpos[feet]),
                         ("foot_mat", d.geom_xmat[feet])):
                ep[k].append(np.array(v, dtype=np.float64))
            if terminated or truncated:
                break
        for k in _C_RECORDS:  # pad a finished episode to the full length (masked by Rollout.length)
            pad = np.zeros_like(ep[k][-1]) if k in _C_FLAGS else ep[k][-1]
            recs[k].append(np.stack(ep[k] + [pad] * (steps - len(ep[k]))))
    gym_env.close()
    rec = {k: np.stack(v) for k, v in recs.items()}
    return _make_rollout(env.task, np.stack(qpos0), np.stack(qvel0), rec, params)
