"""The biped as a Gymnasium env over MuJoCo's C engine: `gymnasium.make("bipedjax/Biped-v0")`.

The same task as the MJX env (`bipedjax.envs.env.BipedEnv`): both call `bipedjax.envs.task.Task` for the
episode draws (physics parameters, copied into this env's `MjModel` at every reset, and the reset
pose) and for each step's observations, reward terms and termination. Only the physics differs:
`mj_step` in float64 instead of `mjx.step` in float32. `tests/test_gym.py` checks that both envs give the
same observations and rewards for the same state and action.

Importing this module registers the env with Gymnasium (`import bipedjax.envs.gym`, or
`gymnasium.make("bipedjax.envs.gym:bipedjax/Biped-v0")`, which imports it); `import bipedjax` alone
does not import Gymnasium.

Keys: `reset(seed=...)` seeds Gymnasium's generator, from which each reset draws a JAX key;
`reset(options={"key": key})` uses a JAX key directly and then draws exactly the physics
parameters and initial pose that `BipedEnv.reset(key)` draws, so an episode can be replayed in
either engine.

Episodes end as in the MJX env: `terminated` on a fall, stray, tip or blown-up physics (reward 0
and the last good observation, `info["nonfinite"]` set); `truncated` at the time limit Tf
(`EnvConfig.episode_seconds`), inside the env (no `TimeLimit` wrapper is needed or added).
`info` holds the step count, every unscaled reward term as `reward/<term>`, and the episode's
physics parameters.

It is a plain Gymnasium env (float32 Box spaces), so Stable-Baselines3, CleanRL and the rest of
the Gymnasium world can use it; `render()` draws an RGB frame with `mujoco.Renderer`
(offscreen; set `MUJOCO_GL=egl` or `osmesa` before importing mujoco on a headless machine).
"""

from __future__ import annotations

import dataclasses
import functools
import json
from typing import Any, Dict, Optional

import gymnasium
import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from bipedjax.config import Config
from bipedjax.config.io import from_dict, to_dict
from bipedjax.envs.randomize import PhysicsParams, scale_params
from bipedjax.envs.robot import ACTION_SIZE, load_model
from bipedjax.envs.task import OBS_SIZE, Feet, Task, observe

ENV_ID = "bipedjax/Biped-v0"


class _JittedTask:
    """A config's task with its per-step functions jitted once (they take numpy arrays)."""

    def __init__(self, config: Config):
        self.task = Task(config)
        self.draw_episode = jax.jit(self.task.draw_episode)
        self.physics_fields = jax.jit(self.task.physics_fields)
        self.step = jax.jit(self.task.step)


@functools.lru_cache(maxsize=8)
def _jitted_task(config_json: str) -> _JittedTask:
    return _JittedTask(from_dict(json.loads(config_json)))


def jitted_task(config: Config) -> _JittedTask:
    """The jitted task for a config, shared by every env built with an equal config."""
    return _jitted_task(json.dumps(to_dict(config), sort_keys=True))


class BipedGymEnv(gymnasium.Env):
    """The paper's biped in MuJoCo's C engine, with the MJX env's task (see the module docstring).

    Args:
      config: the run's `bipedjax.config.Config` (default `Config()`); `config.randomize`
        controls the parameter-space noise (`stds={}` for the nominal robot).
      render_mode: None or "rgb_array".
      width, height: frame size of `render()` in pixels.
      camera: the MJCF camera `render()` looks through ("track" follows the torso), or -1 for
        the free camera.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 40}

    def __init__(self, config: Optional[Config] = None, render_mode: Optional[str] = None,
                 width: int = 640, height: int = 480, camera: Any = "track"):
        super().__init__()
        self.config = (config or Config()).validate()
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.config.env.control_dt))}
        self._fns = jitted_task(self.config)
        self.task = self._fns.task
        self.model = load_model(self.config.env)  # this env's own copy: reset writes its noise into it
        self.data = mujoco.MjData(self.model)
        self.layout = self.task.layout
        self.substeps = self.config.env.substeps
        self.episode_steps = self.config.env.episode_steps
        self.dt = self.config.env.control_dt
        self.reward_scales = dict(self.task.reward_scales)

        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (OBS_SIZE,), np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (ACTION_SIZE,), np.float32)

        self._width, self._height, self._camera = width, height, camera
        self._renderer: Optional[mujoco.Renderer] = None
        self.params: Optional[PhysicsParams] = None
        self._z0 = np.float32(0.0)
        self._obs = np.zeros(OBS_SIZE, np.float32)
        self._prev_action = np.zeros(ACTION_SIZE, np.float32)
        self._feet = Feet.standing()
        self._step_count = 0

    # Gymnasium interface ------------------------------------------------------------------
    def reset(self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None):
        """A new episode.

        options: {"key": a JAX PRNG key} replays `BipedEnv.reset(key)`; {"param_scale": {kind:
        factor}} multiplies the drawn physics factors of `randomize.SCALABLE_KINDS` (e.g. friction
        0.5: half the friction), to test conditions not seen in training.
        """
        super().reset(seed=seed)
        options = options or {}
        key = options.get("key")
        if key is None:
            key = jax.random.PRNGKey(int(self.np_random.integers(0, 2**31 - 1)))
        episode = self._fns.draw_episode(key)
        params = scale_params(episode.params, options.get("param_scale") or {})
        self.params = jax.tree.map(np.asarray, params)
        self.task.write_physics(self.model, params, self._fns.physics_fields)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = np.asarray(episode.qpos)
        self.data.qvel[:] = np.asarray(episode.qvel)
        mujoco.mj_forward(self.model, self.data)
        self._z0 = np.asarray(episode.z0)
        self._obs = np.asarray(episode.obs)
        self._prev_action = np.zeros(ACTION_SIZE, np.float32)
        self._feet = Feet.standing()
        self._step_count = 0
        return self._obs.copy(), self._info({}, False)

    def step(self, action):
        action = np.clip(np.asarray(action, np.float32).reshape(ACTION_SIZE), -1.0, 1.0)
        prev_qvel = self.data.qvel.copy()
        warnings_before = self._bad_physics_warnings()
        self.data.ctrl[:] = action
        for _ in range(self.substeps):
            mujoco.mj_step(self.model, self.data)
        # MuJoCo C resets the data itself (and warns) on a non-finite or huge acceleration, where
        # MJX would let the NaN through: both count as blown up.
        engine_blown_up = self._bad_physics_warnings() > warnings_before
        sole_height = self.task.sole_heights(self.data.geom_xpos, self.data.geom_xmat, self.model.geom_size)
        obs, reward, terms, terminated, blown_up, self._feet = jax.device_get(self._fns.step(
            self.data.qpos, self.data.qvel, prev_qvel, action, self._prev_action, self._z0, self._obs, self._feet,
            sole_height, np.bool_(engine_blown_up)))
        self._obs = np.asarray(obs)
        self._prev_action = action
        self._step_count += 1
        terminated = bool(terminated)
        truncated = self._step_count >= self.episode_steps and not terminated
        info = self._info({f"reward/{k}": float(v) for k, v in terms.items()}, bool(blown_up))
        return self._obs.copy(), float(reward), terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self._height, self._width)
        self._renderer.update_scene(self.data, camera=self._camera)
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # helpers -----------------------------------------------------------------------------
    def set_state(self, qpos, qvel, prev_action=None, z0=None, qacc_warmstart=None, feet=None) -> np.ndarray:
        """Put the physics in a given state (e.g. an MJX env's), keeping the episode's parameters.

        Returns the observation of that state. `prev_action` (default: unchanged) is the action
        the next reward's u_{t-1} refers to; `z0` the episode's initial torso height;
        `qacc_warmstart` (default zeros) the solver's warm start, which matters at the few solver
        iterations the config uses; `feet` (a `task.Feet`, default: unchanged) the feet's contact
        state that the next step's touchdowns are judged from.
        """
        self.data.qpos[:] = np.asarray(qpos, np.float64)
        self.data.qvel[:] = np.asarray(qvel, np.float64)
        self.data.qacc_warmstart[:] = 0.0 if qacc_warmstart is None else np.asarray(qacc_warmstart, np.float64)
        mujoco.mj_forward(self.model, self.data)
        if prev_action is not None:
            self._prev_action = np.asarray(prev_action, np.float32)
        if z0 is not None:
            self._z0 = np.asarray(z0, np.float32)
        if feet is not None:
            self._feet = Feet(*(np.asarray(x, np.float32) for x in feet))
        self._obs = np.asarray(observe(
            jnp.asarray(self.data.qpos, jnp.float32), jnp.asarray(self.data.qvel, jnp.float32),
            jnp.asarray(self._prev_action), self._z0, self.layout))
        return self._obs.copy()

    def _bad_physics_warnings(self) -> int:
        return int(self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)

    def _info(self, terms: Dict[str, float], nonfinite: bool) -> Dict[str, Any]:
        return {"step": self._step_count, "nonfinite": nonfinite, "z0": float(self._z0),
                "params": _params_dict(self.params),
                **terms}


def _params_dict(params: Optional[PhysicsParams]) -> Dict[str, float]:
    if params is None:
        return {}
    return {f.name: float(getattr(params, f.name)) for f in dataclasses.fields(params)}


def register() -> None:
    """Register `bipedjax/Biped-v0` with Gymnasium (done on `import bipedjax`)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="bipedjax.envs.gym:BipedGymEnv")


register()
