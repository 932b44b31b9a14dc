"""Parameter-space noise: drawn per env and per reset, and the physics really uses it."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from bipedjax import BipedEnv
from bipedjax.config import Config, ConfigError, EnvConfig, RandomizeConfig
from bipedjax.envs.randomize import KINDS, PhysicsParams, initial_torso_height, model_fields, sample_params

ALL_ON = RandomizeConfig(stds={kind: 0.1 for kind in KINDS})


def draw(cfg, seed, n=64):
    return jax.vmap(lambda k: sample_params(k, cfg))(jax.random.split(jax.random.PRNGKey(seed), n))


def test_envs_differ_and_keys_repeat():
    a, b = draw(ALL_ON, 0), draw(ALL_ON, 0)
    jax.tree.map(np.testing.assert_array_equal, a, b)
    for name, values in vars(a).items():
        values = np.asarray(values)
        assert len(np.unique(values)) == len(values), name  # every env its own value
        assert abs(values.mean() - 1) < 0.05 and 0.05 < values.std() < 0.15, name  # 1 + N(0, 0.1)


def test_switches_and_clipping():
    contacts_only = draw(RandomizeConfig(), 1)  # the default: the paper's contact noise
    for name in ("thigh_length", "shank_length", "foot_size", "torso_size", "mass"):
        np.testing.assert_array_equal(getattr(contacts_only, name), 1.0)
    assert np.asarray(contacts_only.friction).std() > 0
    for no_friction in (draw(RandomizeConfig(stds={**ALL_ON.stds, "friction": 0.0}), 1),  # at 0 or absent: off
                        draw(RandomizeConfig(stds={k: v for k, v in ALL_ON.stds.items() if k != "friction"}), 1)):
        np.testing.assert_array_equal(no_friction.friction, 1.0)
        assert np.asarray(no_friction.mass).std() > 0
    # the other kinds draw the same factors whichever kinds are off (each kind its own key)
    np.testing.assert_array_equal(draw(ALL_ON, 1).mass, no_friction.mass)
    off = draw(RandomizeConfig(stds={}), 1)
    jax.tree.map(lambda v: np.testing.assert_array_equal(v, 1.0), off)
    wide = draw(RandomizeConfig(stds={"friction": 10.0}), 2)
    assert np.asarray(wide.friction).min() == pytest.approx(0.5) and np.asarray(wide.friction).max() == pytest.approx(1.5)
    with pytest.raises(ConfigError, match=r"randomize.stds\['friction'\] must be >= 0"):
        Config(randomize=RandomizeConfig(stds={"friction": -0.1})).validate()
    with pytest.raises(ConfigError, match="unknown noise kind 'gravity'"):
        Config(randomize=RandomizeConfig(stds={"gravity": 0.1})).validate()


def test_parameters_change_at_every_reset(short_env):
    state = short_env.reset(jax.random.split(jax.random.PRNGKey(3), 4))  # 4 envs: test_env's compiled shapes
    first = np.asarray(state.info["params"].contact_stiffness)
    assert first[0] != first[1]
    seen = [first]
    for _ in range(2 * short_env.env.episode_steps):  # two 10-step episodes
        state = short_env.step(state, jnp.zeros((4, 6)))
        seen.append(np.asarray(state.info["params"].contact_stiffness))
    assert len(np.unique(np.stack(seen)[:, 0])) >= 3  # initial draw + one per reset


def test_model_fields_scale_the_physics():
    env = BipedEnv(Config(env=EnvConfig(init_joint_noise=0.0)))  # the pose without the joint noise
    n = env.task.nominal
    p = PhysicsParams.nominal().replace(friction=jnp.float32(0.5), contact_stiffness=jnp.float32(1.2),
                                        contact_damping=jnp.float32(0.8), thigh_length=jnp.float32(1.2),
                                        foot_size=jnp.float32(1.1), mass=jnp.float32(1.3))
    f = {k: np.asarray(v) for k, v in model_fields(n, p).items()}
    np.testing.assert_allclose(f["pair_friction"][:, :2], 0.5 * n.pair_friction[:, :2], rtol=1e-6)
    np.testing.assert_allclose(f["pair_friction"][:, 2:], n.pair_friction[:, 2:], rtol=1e-6)
    np.testing.assert_allclose(f["pair_solref"], n.pair_solref * [1.2, 0.8], rtol=1e-6)
    np.testing.assert_allclose(f["body_pos"][n.shank_bodies], 1.2 * n.body_pos[n.shank_bodies], rtol=1e-6)
    np.testing.assert_allclose(f["body_mass"][n.thigh_bodies], 1.2 * 1.3 * n.body_mass[n.thigh_bodies], rtol=1e-5)
    np.testing.assert_allclose(f["body_mass"][n.foot_bodies], 1.1**3 * 1.3 * n.body_mass[n.foot_bodies], rtol=1e-5)
    # In the C engine, the perturbed robot's reset pose stands exactly on its soles.
    model = mujoco.MjModel.from_xml_path(env.config.env.model_path)
    for name, value in f.items():
        getattr(model, name)[:] = value
    qpos, _, z0 = env.task.initial_state(p, jax.random.PRNGKey(0))
    assert float(z0) == pytest.approx(float(initial_torso_height(n, p, env.task.hip_angle)))
    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(qpos)
    mujoco.mj_kinematics(model, data)
    for g in n.foot_geoms:
        sole = data.geom_xpos[g, 2] - model.geom_size[g, 2]
        assert sole == pytest.approx(0.0, abs=1e-5)


def test_lower_friction_slips_more(short_env):
    """Same state, same actions, only the friction differs: the feet slide further on ice."""
    state = short_env.reset(jax.random.split(jax.random.PRNGKey(4), 4))
    params = state.info["params"].replace(
        friction=jnp.asarray([0.1, 1.5, 1.0, 1.0], jnp.float32), contact_stiffness=jnp.ones(4),
        contact_damping=jnp.ones(4))
    qvel = state.pipeline_state.qvel.at[:, 0].set(0.6)  # a shove forward
    state = state.replace(info={**state.info, "params": params},
                          pipeline_state=state.pipeline_state.replace(qvel=qvel))
    action = jnp.zeros((4, 6))
    feet = short_env.env.task.nominal.foot_geoms
    for _ in range(4):
        state = short_env.step(state, action)
    slip = np.abs(np.asarray(state.pipeline_state.geom_xpos[:, feet, 0])).mean(axis=1)  # feet start at x = 0
    assert slip[0] > 3 * slip[1]
