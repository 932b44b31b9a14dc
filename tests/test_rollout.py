"""Recorded rollouts: the feet's sole heights, the per-episode physics, and an MJX rollout that
is compiled once and reused with new actor parameters (as in-training evaluation calls it)."""

import math

import jax
import numpy as np
import pytest

from bipedjax import BipedEnv
from bipedjax.config import AgentConfig, Config, EnvConfig
from bipedjax.agents.networks import make_networks
from bipedjax.envs.robot import leg_geometry
from bipedjax.envs.robot import ACTION_SIZE, sole_heights
from bipedjax.evaluation.rollout import MjxRollout, episode_physics
from bipedjax.envs.task import OBS_SIZE, Task


def test_sole_height_of_a_tilted_box():
    half = np.array([0.025, 0.02, 0.005])
    identity = np.eye(3).reshape(9)
    assert sole_heights(np.array([0, 0, 0.005]), identity, half) == pytest.approx(0.0)
    a = 0.1  # pitched about y: the toe dips by 0.025 sin(a), the sole by 0.005 cos(a)
    rot = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]]).reshape(9)
    expected = 0.01 - 0.025 * math.sin(a) - 0.005 * math.cos(a)
    assert sole_heights(np.array([0, 0, 0.01]), rot, half) == pytest.approx(expected)


def test_episode_physics_follows_the_factors():
    task = Task(Config())
    nominal = {"contact_stiffness": 1.0, "contact_damping": 1.0, "friction": 1.0, "thigh_length": 1.0,
               "shank_length": 1.0, "foot_size": 1.0, "torso_size": 1.0, "mass": 1.0}
    scaled = {**nominal, "thigh_length": 1.2, "shank_length": 0.9, "foot_size": 1.1, "mass": 1.5}
    mass, leg, feet = episode_physics(task, [nominal, scaled])
    g = leg_geometry(task.nominal)
    assert leg[0] == pytest.approx(g.thigh + g.shank, rel=1e-6)
    assert leg[1] == pytest.approx(1.2 * g.thigh + 0.9 * g.shank, rel=1e-6)
    foot = task.nominal.foot_geoms[0]
    np.testing.assert_allclose(feet, [task.nominal.geom_size[foot], 1.1 * task.nominal.geom_size[foot]], rtol=1e-6)
    n = task.nominal
    body_mass = n.body_mass.copy()
    assert mass[0] == pytest.approx(body_mass.sum(), rel=1e-6)
    body_mass[n.thigh_bodies] *= 1.2  # a link's mass follows its volume: the cylinders' length,
    body_mass[n.shank_bodies] *= 0.9
    body_mass[n.foot_bodies] *= 1.1**3  # the boxes' cube
    assert mass[1] == pytest.approx(1.5 * body_mass.sum(), rel=1e-6)


def test_mjx_rollout_compiles_once_for_new_actor_params():
    env = BipedEnv(Config(env=EnvConfig(episode_seconds=0.1)), auto_reset=False)  # 4-step episodes
    actor, _ = make_networks(AgentConfig(actor_hidden=(8,)), ACTION_SIZE)
    rollout = MjxRollout(env, actor.apply)
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    params = [actor.init(jax.random.PRNGKey(k), np.zeros(OBS_SIZE, np.float32)) for k in (1, 2)]
    first, second = rollout(params[0], keys), rollout(params[1], keys)
    assert rollout.program._cache_size() == 1  # the second actor ran on the first one's program
    assert first.qpos.shape == (2, env.episode_steps + 1, env.task.mj_model.nq)
    assert first.length.tolist() == [env.episode_steps] * 2 and not first.fell.any()
    np.testing.assert_array_equal(first.qpos[:, 0], second.qpos[:, 0])  # the same keys: the same resets
    assert first.params == second.params
    assert not np.array_equal(first.torque, second.torque)  # ... acted on by another actor

    with pytest.raises(ValueError, match="auto_reset=False"):
        MjxRollout(BipedEnv(env.config), actor.apply)
