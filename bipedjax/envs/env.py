"""The biped as a pure-JAX MJX environment (brax `Env` interface), batched with `jax.vmap`.

`reset(key) -> State` and `step(state, action) -> State` act on one env; `jax.vmap` them for a
batch. The step runs `substeps` physics steps of `mjx.step` under a model carrying this env's
physical parameters (`randomize`), computes the 29 observations, the reward terms and
termination (`task`, shared with the C-engine env), and, unless built with
`auto_reset=False`, resets a finished env in place:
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
from brax.envs import base as brax_base
from flax import struct

from mujoco import mjx

from bipedjax.config import TERM_NAMES, Config
from bipedjax.envs.randomize import apply_params
from bipedjax.envs.robot import ACTION_SIZE
from bipedjax.envs.task import OBS_SIZE, Feet, Task


# One jitted physics step for every program of the process: jax keeps its trace, so the training
# chunk, the in-training evaluator and any other program that steps the env reuse it instead of
# running MJX's Python again (seconds each). Inlined into the caller's trace: as a call of its own,
# XLA compiles the default pipeline's physics to other roundings (123 of its 196 state leaves).
_physics_step = jax.jit(mjx.step, inline=True)


@struct.dataclass
class State(brax_base.State):
    """brax's env State (`pipeline_state` is the MJX data) plus the time-limit flag."""

    truncation: jax.Array = struct.field(default=None)

    @property
    def data(self) -> mjx.Data:
        return self.pipeline_state


_RESET_FIELDS = ("qpos", "qvel", "qacc_warmstart", "ctrl", "time")
"""The MJX data fields a reset writes: what the next mjx.step reads rather than recomputes."""


class BipedEnv(brax_base.Env):
    """The paper's biped on MJX. `BipedEnv()` uses the default `Config`; `env.task` is the task."""

    def __init__(self, config: Optional[Config] = None, auto_reset: bool = True):
        self.config = (config or Config()).validate()
        self.auto_reset = auto_reset
        self.task = Task(self.config)
        # on this process's first device: in a distributed run jax's default device 0 may be another
        # process's (the arrays enter the jitted programs as constants, wherever those run)
        device = jax.local_devices()[0]
        self.mjx_model = mjx.put_model(self.task.mj_model, device=device, impl="jax")
        self._template = mjx.make_data(self.mjx_model, device=device, impl="jax")

    # brax Env interface -------------------------------------------------------------------
    @property
    def observation_size(self) -> int:
        return OBS_SIZE

    @property
    def action_size(self) -> int:
        return ACTION_SIZE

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
        episode = self.task.draw_episode(rng)
        data = self._reset_data(self._template, episode.qpos, episode.qvel)
        zero = jnp.zeros((), jnp.float32)
        info = {
            "rng": episode.key,
            "params": episode.params,
            "z0": episode.z0,
            "prev_action": jnp.zeros(ACTION_SIZE, jnp.float32),
            "step": jnp.zeros((), jnp.int32),
            "final_obs": episode.obs,
            "feet": Feet.standing(),
        }
        return State(pipeline_state=data, obs=episode.obs, reward=zero, done=zero, metrics=self._metrics(
            {name: zero for name in TERM_NAMES}, zero), info=info, truncation=zero)

    def step(self, state: State, action: jax.Array) -> State:
        cfg = self.config.env
        info = state.info
        action = jnp.clip(action.astype(jnp.float32), -1.0, 1.0)
        before = state.pipeline_state
        model = apply_params(self.mjx_model, self.task.nominal, info["params"])
        data = jax.lax.fori_loop(0, cfg.substeps, lambda _, d: _physics_step(model, d), before.replace(ctrl=action))

        sole_height = self.task.sole_heights(data.geom_xpos, data.geom_xmat, model.geom_size)
        obs, reward, terms, terminated, blown_up, feet = self.task.step(
            data.qpos, data.qvel, before.qvel, action, info["prev_action"], info["z0"], state.obs, info["feet"],
            sole_height)
        step = info["step"] + 1
        truncated = (step >= cfg.episode_steps) & ~terminated
        info = {**info, "prev_action": action, "step": step, "final_obs": obs, "feet": feet}
        next_state = State(
            pipeline_state=data, obs=obs, reward=reward.astype(jnp.float32),
            done=terminated.astype(jnp.float32),
            # Keys that wrappers added (brax's EvalWrapper adds "reward") are kept, as brax envs do.
            metrics={**state.metrics, **self._metrics(terms, blown_up.astype(jnp.float32))},
            info=info, truncation=truncated.astype(jnp.float32))
        if self.auto_reset:
            next_state = self._reset_finished(next_state, terminated | truncated)
        return next_state

    # helpers -----------------------------------------------------------------------------
    def _reset_data(self, data: mjx.Data, qpos: jax.Array, qvel: jax.Array) -> mjx.Data:
        # Only the state that the next mjx.step reads (_RESET_FIELDS) is reset; it recomputes the rest.
        return data.replace(
            qpos=qpos, qvel=qvel, qacc_warmstart=jnp.zeros_like(data.qacc_warmstart),
            ctrl=jnp.zeros_like(data.ctrl), time=jnp.zeros_like(data.time))

    def _reset_finished(self, state: State, finished: jax.Array) -> State:
        rng, reset_key = jax.random.split(state.info["rng"])
        episode = self.task.draw_episode(reset_key)

        def pick(new, old):
            return jnp.where(finished, new, old)

        data = state.pipeline_state
        fresh = self._reset_data(data, episode.qpos, episode.qvel)
        data = data.replace(**{f: pick(getattr(fresh, f), getattr(data, f)) for f in _RESET_FIELDS})
        info = {
            **state.info,
            "rng": rng,
            "params": jax.tree.map(pick, episode.params, state.info["params"]),
            "z0": pick(episode.z0, state.info["z0"]),
            "prev_action": pick(jnp.zeros_like(state.info["prev_action"]), state.info["prev_action"]),
            "step": pick(jnp.zeros_like(state.info["step"]), state.info["step"]),
            "feet": jax.tree.map(pick, Feet.standing(), state.info["feet"]),
        }
        return state.replace(pipeline_state=data, obs=pick(episode.obs, state.obs), info=info)

    @staticmethod
    def _metrics(terms, nonfinite):
        metrics = {f"reward/{name}": value.astype(jnp.float32) for name, value in terms.items()}
        metrics["env/nonfinite_resets"] = nonfinite
        return metrics
