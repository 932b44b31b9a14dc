"""Parameter-space noise: per-env physics drawn at every reset, applied inside the vmapped step.

Unlike brax's `DomainRandomizationVmapWrapper`, which draws one batched model at wrap time and
keeps it for the whole run, each env here carries its own `PhysicsParams` in its state; a reset
draws new ones, and `apply_params` writes them into the MJX model fields inside the per-env step.
Under `jax.vmap` the replaced fields become batched, so thousands of envs step with thousands of
different models in one XLA program, and nothing is re-drawn or re-batched on the host.

Every parameter is a dimensionless factor on its nominal value: nominal * clip(1 + N(0, std),
min_scale, max_scale), factor 1 when its kind is switched off.

Contact: the foot-floor pairs use MuJoCo's direct solref form (-stiffness, -damping), so the
stiffness and damping factors multiply solref[0] and solref[1]; friction multiplies the two
sliding coefficients. Dimensions: a length factor scales a link's geometry, its child's
attachment point and its centre of mass; its mass follows its volume (a cylinder's with its
length, a box's with the cube) and its inertia is recomputed for the cylinder and scaled by the
fifth power for the boxes. The constraint regularizers (`*_invweight0`) keep their nominal values,
as in MuJoCo Playground's randomizers: they only soften the constraints slightly differently.
"""

from __future__ import annotations

from typing import Dict

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from bipedjax.config.env import NOISE_KINDS, RandomizeConfig
from bipedjax.envs.robot import Nominal, leg_geometry

KINDS = NOISE_KINDS
POSE_KINDS = ("leg_length", "foot_size", "torso_size")
"""Kinds that change the reset pose (the dimensions set the initial torso height)."""
SCALABLE_KINDS = tuple(kind for kind in KINDS if kind not in POSE_KINDS)
"""Kinds that `scale_params` may change after the draw: those that leave the reset pose alone."""


@struct.dataclass
class PhysicsParams:
    """One env's physical parameters, as factors on the nominal model (all scalars)."""

    contact_stiffness: jax.Array
    contact_damping: jax.Array
    friction: jax.Array
    thigh_length: jax.Array
    shank_length: jax.Array
    foot_size: jax.Array
    torso_size: jax.Array
    mass: jax.Array

    @classmethod
    def nominal(cls) -> "PhysicsParams":
        one = jnp.ones((), jnp.float32)
        return cls(*([one] * 8))


def sample_params(key: jax.Array, cfg: RandomizeConfig) -> PhysicsParams:
    """Draw one env's factors; kinds that are off (absent from cfg.stds, or at 0) stay at 1."""
    keys = jax.random.split(key, len(KINDS) + 1)

    def factor(k, kind):
        std = cfg.std(kind)
        if std == 0:
            return jnp.ones((), jnp.float32)
        return jnp.clip(1.0 + std * jax.random.normal(k, (), jnp.float32), cfg.min_scale, cfg.max_scale)

    f = {kind: factor(k, kind) for k, kind in zip(keys, KINDS)}
    # The upper and lower leg lengths draw independently (one pair per env, shared by both legs).
    shank = factor(keys[-1], "leg_length")
    return PhysicsParams(
        contact_stiffness=f["contact_stiffness"],
        contact_damping=f["contact_damping"],
        friction=f["friction"],
        thigh_length=f["leg_length"],
        shank_length=shank,
        foot_size=f["foot_size"],
        torso_size=f["torso_size"],
        mass=f["mass"],
    )


def apply_params(model, nominal: Nominal, p: PhysicsParams):
    """The MJX model with this env's parameters written into its fields (call inside vmap)."""
    return model.tree_replace(model_fields(nominal, p))


def model_fields(nominal: Nominal, p: PhysicsParams) -> Dict[str, jax.Array]:
    """The model fields, by MjModel name, that carry this env's parameters.

    The MJX env writes them with `Model.tree_replace`; the C-engine env (`bipedjax.envs.gym`) copies
    them into its `MjModel`: one definition of the noise for both engines.
    """
    n = nominal
    solref = jnp.asarray(n.pair_solref) * jnp.stack([p.contact_stiffness, p.contact_damping])
    friction = jnp.asarray(n.pair_friction).at[:, :2].multiply(p.friction)

    geom_size = jnp.asarray(n.geom_size)
    geom_pos = jnp.asarray(n.geom_pos)
    body_pos = jnp.asarray(n.body_pos)
    body_ipos = jnp.asarray(n.body_ipos)
    body_mass = jnp.asarray(n.body_mass)
    body_inertia = jnp.asarray(n.body_inertia)

    # Torso box: every dimension and the hip attachment points scale with torso_size.
    s = p.torso_size
    geom_size = geom_size.at[n.torso_geom].multiply(s)
    body_pos = body_pos.at[n.thigh_bodies].multiply(s)
    body_mass = body_mass.at[n.torso_body].multiply(s**3)
    body_inertia = body_inertia.at[n.torso_body].multiply(s**5)

    # Leg cylinders: length (half-length size[1]), centre, CoM and the child's joint move together.
    for bodies, geoms, children, s in ((n.thigh_bodies, n.thigh_geoms, n.shank_bodies, p.thigh_length),
                                       (n.shank_bodies, n.shank_geoms, n.foot_bodies, p.shank_length)):
        geom_size = geom_size.at[geoms, 1].multiply(s)
        geom_pos = geom_pos.at[geoms].multiply(s)
        body_ipos = body_ipos.at[bodies].multiply(s)
        body_pos = body_pos.at[children].multiply(s)
        mass = body_mass[bodies] * s
        radius, length = geom_size[geoms, 0], 2 * geom_size[geoms, 1]
        transverse = mass * (3 * radius**2 + length**2) / 12
        body_mass = body_mass.at[bodies].set(mass)
        body_inertia = body_inertia.at[bodies].set(jnp.stack([transverse, transverse, mass * radius**2 / 2], -1))

    # Foot box: all dimensions; it hangs below the ankle so its centre scales too.
    s = p.foot_size
    geom_size = geom_size.at[n.foot_geoms].multiply(s)
    geom_pos = geom_pos.at[n.foot_geoms].multiply(s)
    body_ipos = body_ipos.at[n.foot_bodies].multiply(s)
    body_mass = body_mass.at[n.foot_bodies].multiply(s**3)
    body_inertia = body_inertia.at[n.foot_bodies].multiply(s**5)

    body_mass = body_mass * p.mass
    body_inertia = body_inertia * p.mass
    return {
        "pair_solref": solref,
        "pair_friction": friction,
        "geom_size": geom_size,
        "geom_pos": geom_pos,
        "body_pos": body_pos,
        "body_ipos": body_ipos,
        "body_mass": body_mass,
        "body_inertia": body_inertia,
    }


def initial_torso_height(nominal: Nominal, p: PhysicsParams, knee_angle_half) -> jax.Array:
    """Torso-centre height that puts the flat feet's soles on the floor.

    With hip = a, knee = -2a, ankle = a both leg links lean by a from vertical and the foot is
    level, so the hips stand (thigh + shank) cos(a) above the ankles, which stand one foot
    thickness above the floor.
    """
    g = leg_geometry(nominal, p)
    return g.foot + (g.thigh + g.shank) * jnp.cos(knee_angle_half) + g.hip_drop


def scale_params(params: PhysicsParams, scale: Dict[str, float]) -> PhysicsParams:
    """The drawn factors times `scale` ({kind: factor}, kinds in SCALABLE_KINDS): conditions not
    seen in training (evaluate.py's physics.<kind>=<factor>). Factors are numbers > 0, or traced
    float32 scalars (an input of a compiled rollout)."""
    for kind, factor in scale.items():
        if kind not in SCALABLE_KINDS:
            raise ValueError(f"cannot scale physics parameter {kind!r}; choose from {', '.join(SCALABLE_KINDS)}")
        if not isinstance(factor, jax.Array) and not (isinstance(factor, (int, float)) and np.isfinite(factor)
                                                      and factor > 0):
            raise ValueError(f"physics scale {kind}={factor!r} must be a number > 0")
    return params.replace(**{k: getattr(params, k) * jnp.asarray(v, jnp.float32) for k, v in scale.items()})


def write_model_fields(mj_model: mujoco.MjModel, fields: Dict[str, jax.Array]) -> None:
    """Copy `model_fields` output into a C-engine MjModel in place (the Gymnasium env, video)."""
    for name, value in fields.items():
        getattr(mj_model, name)[...] = np.asarray(value)
