"""The biped as a pure-JAX MJX environment (brax `Env` interface), batched with `jax.vmap`.

`reset(key) -> State` and `step(state, action) -> State` act on one env; `jax.vmap` them for a
batch. The step runs `substeps` physics steps of `mjx.step` under a model carrying this env's
physical parameters (`bipedjax.randomize`), computes the 29 observations, the reward terms and
termination, and, unless built with `auto_reset=False`, resets a finished env in place:
`state.obs` is then the new episode's first observation and `info["final_obs"]` the true last
one, for bootstrapping a time-limit truncation.

`state.done` is a termination (fall, stray, tip, or blown-up physics) and `state.truncation` the
time limit Tf; an env resets when either is set. An env whose physics goes non-finite or exceeds
`EnvConfig.max_qvel` is terminated with reward 0 and its last finite observation as final
observation, and counted in `metrics["env/nonfinite_resets"]`, so NaN never leaves the env.
"""

from __future__ import annotations

from typing import Optional

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.envs import base as brax_base
from flax import struct

from mujoco import mjx

from bipedjax import rewards, task
from bipedjax.config import Config
from bipedjax.randomize import PhysicsParams, apply_params, initial_torso_height, nominal_from_model, sample_params


@struct.dataclass
class State(brax_base.State):
    """brax's env State (`pipeline_state` is the MJX data) plus the time-limit flag."""

    truncation: jax.Array = struct.field(default=None)

    @property
    def data(self) -> mjx.Data:
        return self.pipeline_state


def load_model(config: Config) -> mujoco.MjModel:
    """The MuJoCo model with the config's timestep and solver settings."""
    try:
        mj_model = mujoco.MjModel.from_xml_path(config.env.model_path)
    except ValueError as err:  # mujoco's parse errors name the file and line
        raise ValueError(f"cannot load the biped model {config.env.model_path}: {err}") from err
    mj_model.opt.timestep = config.env.physics_dt
    mj_model.opt.iterations = config.env.solver_iterations
    mj_model.opt.ls_iterations = config.env.solver_ls_iterations
    return mj_model


_RESET_FIELDS = ("qpos", "qvel", "qacc_warmstart", "ctrl", "time")
"""The MJX data fields a reset writes: what the next mjx.step reads rather than recomputes."""


class BipedEnv(brax_base.Env):
    """The paper's biped on MJX. `BipedEnv()` uses the default `Config`."""

    def __init__(self, config: Optional[Config] = None, auto_reset: bool = True):
        self.config = (config or Config()).validate()
        self.auto_reset = auto_reset
        self.mj_model = load_model(self.config)
        self.mjx_model = mjx.put_model(self.mj_model, impl="jax")
        self.layout = task.make_layout(self.mj_model)
        self.nominal = nominal_from_model(self.mj_model)
        self.reward_scales = rewards.reward_scales(self.config.reward)
        self._template = mjx.make_data(self.mjx_model, impl="jax")
        self._hip_angle = _initial_hip_angle(self.nominal, self.config.env.init_hip_height)

    # brax Env interface -------------------------------------------------------------------
    @property
    def observation_size(self) -> int:
        return task.OBS_SIZE

    @property
    def action_size(self) -> int:
        return task.ACTION_SIZE

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def dt(self) -> float:
        return self.config.env.control_dt

    @property
    def episode_steps(self) -> int:
        return self.config.env.episode_steps

    def reset(self, rng: jax.Array) -> State:
        params, qpos, z0, obs, key_next = self.draw_episode(rng)
        data = self._reset_data(self._template, qpos)
        zero = jnp.zeros((), jnp.float32)
        info = {
            "rng": key_next,
            "params": params,
            "z0": z0,
            "prev_action": jnp.zeros(task.ACTION_SIZE, jnp.float32),
            "step": jnp.zeros((), jnp.int32),
            "final_obs": obs,
        }
        return State(pipeline_state=data, obs=obs, reward=zero, done=zero, metrics=self._metrics(
            {name: zero for name in rewards.TERM_NAMES}, zero), info=info, truncation=zero)

    def draw_episode(self, rng: jax.Array):
        """A new episode's draws for a key: (params, qpos, z0, first obs, the key to carry on).

        Shared with the C-engine env (`bipedjax.gym`), so one key gives one episode in both."""
        key_params, key_pose, key_next = jax.random.split(rng, 3)
        params = sample_params(key_params, self.config.randomize)
        qpos, z0 = self.initial_qpos(params, key_pose)
        obs = task.observe(qpos, jnp.zeros(self.mj_model.nv, jnp.float32),
                           jnp.zeros(task.ACTION_SIZE, jnp.float32), z0, self.layout)
        return params, qpos, z0, obs, key_next

    def step(self, state: State, action: jax.Array) -> State:
        cfg = self.config.env
        info = state.info
        action = jnp.clip(action.astype(jnp.float32), -1.0, 1.0)
        before = state.pipeline_state
        model = apply_params(self.mjx_model, self.nominal, info["params"])
        data = jax.lax.fori_loop(0, cfg.substeps, lambda _, d: mjx.step(model, d), before.replace(ctrl=action))

        obs, reward, terms, terminated, blown_up = self.task_step(
            data.qpos, data.qvel, before.qvel, action, info["prev_action"], info["z0"], state.obs)
        step = info["step"] + 1
        truncated = (step >= cfg.episode_steps) & ~terminated
        info = {**info, "prev_action": action, "step": step, "final_obs": obs}
        next_state = State(
            pipeline_state=data, obs=obs, reward=reward.astype(jnp.float32),
            done=terminated.astype(jnp.float32),
            # Keys that wrappers added (brax's EvalWrapper adds "reward") are kept, as brax envs do.
            metrics={**state.metrics, **self._metrics(terms, blown_up.astype(jnp.float32))},
            info=info, truncation=truncated.astype(jnp.float32))
        if self.auto_reset:
            next_state = self._reset_finished(next_state, terminated | truncated)
        return next_state

    def task_step(self, qpos, qvel, prev_qvel, action, prev_action, z0, prev_obs, engine_blown_up=False):
        """The task's view of one control step, after the physics ran (shared with `bipedjax.gym`).

        Returns (obs, reward, terms, terminated, blown_up). A blown-up step (non-finite or
        exceeding max_qvel, or flagged by the engine) reports nothing from the bad physics:
        reward and terms 0, the last good observation `prev_obs`, and terminates.
        """
        cfg = self.config.env
        qpos, qvel = qpos.astype(jnp.float32), qvel.astype(jnp.float32)
        blown_up = task.is_blown_up(qpos, qvel, cfg.max_qvel) | engine_blown_up
        inputs = rewards.RewardInputs(
            qpos=qpos, qvel=qvel, prev_qvel=prev_qvel.astype(jnp.float32), action=action,
            prev_action=prev_action, z0=z0, control_dt=cfg.control_dt, episode_seconds=cfg.episode_seconds)
        terms = rewards.compute_terms(inputs)
        reward = rewards.total_reward(terms, self.reward_scales)
        obs = task.observe(qpos, qvel, action, z0, self.layout)
        reward = jnp.where(blown_up, 0.0, reward).astype(jnp.float32)
        terms = {k: jnp.where(blown_up, 0.0, v) for k, v in terms.items()}
        obs = jnp.where(blown_up, prev_obs, obs)
        terminated = task.is_terminated(qpos, cfg) | blown_up
        return obs, reward, terms, terminated, blown_up

    # helpers -----------------------------------------------------------------------------
    def initial_qpos(self, params: PhysicsParams, key: jax.Array):
        """The reset pose: upright torso, knees bent, feet flat on the floor. Returns (qpos, z0)."""
        a = self._hip_angle
        z0 = initial_torso_height(self.nominal, params, a).astype(jnp.float32)
        joints = jnp.asarray([a, -2 * a, a], jnp.float32)  # hip, knee, ankle per leg (model order)
        qpos = jnp.asarray(self.mj_model.qpos0, jnp.float32)
        qpos = qpos.at[2].set(z0).at[7:13].set(jnp.concatenate([joints, joints]))
        noise = self.config.env.init_joint_noise
        if noise > 0:
            qpos = qpos.at[7:13].add(jax.random.uniform(key, (6,), jnp.float32, -noise, noise))
        return qpos, z0

    def _reset_data(self, data: mjx.Data, qpos: jax.Array) -> mjx.Data:
        # Only the state that the next mjx.step reads (_RESET_FIELDS) is reset; it recomputes the rest.
        return data.replace(
            qpos=qpos, qvel=jnp.zeros_like(data.qvel), qacc_warmstart=jnp.zeros_like(data.qacc_warmstart),
            ctrl=jnp.zeros_like(data.ctrl), time=jnp.zeros_like(data.time))

    def _reset_finished(self, state: State, finished: jax.Array) -> State:
        rng, reset_key = jax.random.split(state.info["rng"])
        params, qpos, z0, obs, _ = self.draw_episode(reset_key)

        def pick(new, old):
            return jnp.where(finished, new, old)

        data = state.pipeline_state
        fresh = self._reset_data(data, qpos)
        data = data.replace(**{f: pick(getattr(fresh, f), getattr(data, f)) for f in _RESET_FIELDS})
        info = {
            **state.info,
            "rng": rng,
            "params": jax.tree.map(pick, params, state.info["params"]),
            "z0": pick(z0, state.info["z0"]),
            "prev_action": pick(jnp.zeros_like(state.info["prev_action"]), state.info["prev_action"]),
            "step": pick(jnp.zeros_like(state.info["step"]), state.info["step"]),
        }
        return state.replace(pipeline_state=data, obs=pick(obs, state.obs), info=info)

    @staticmethod
    def _metrics(terms, nonfinite):
        metrics = {f"reward/{name}": value.astype(jnp.float32) for name, value in terms.items()}
        metrics["env/nonfinite_resets"] = nonfinite
        return metrics


def _initial_hip_angle(nominal, hip_height: float) -> float:
    """Hip flexion a (knee -2a, ankle a) that puts the nominal hips `hip_height` above the floor."""
    n = nominal
    thigh = -n.body_pos[n.shank_bodies[0], 2]
    shank = -n.body_pos[n.foot_bodies[0], 2]
    foot = -(n.geom_pos[n.foot_geoms[0], 2] - n.geom_size[n.foot_geoms[0], 2])
    cos_a = (hip_height - foot) / (thigh + shank)
    if not 0.0 < cos_a <= 1.0:
        raise ValueError(f"env.init_hip_height {hip_height} m is out of reach of legs {thigh + shank:.3f} m long")
    return float(np.arccos(cos_a))
