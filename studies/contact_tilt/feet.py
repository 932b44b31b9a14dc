"""The feet as 4 corner spheres each: the study's own copy of the helper that `env.foot_contacts=
spheres` used (`bipedjax/robot.py` before the package dropped the option, issue 44). The package's
model has box feet only; this builds the sphere-feet model from its XML for the comparison."""

from __future__ import annotations

import itertools
import re

import mujoco

SOLE_SPHERE_RADIUS = 0.003
"""Radius of the corner spheres, m (inset by it from the sole's corners)."""


def corner_sphere_feet_xml(xml: str, radius: float = SOLE_SPHERE_RADIUS) -> str:
    """The biped's MJCF with each foot's box-floor pair replaced by 4 corner spheres.

    The box geom stays (visual and for the env's foot-size bookkeeping, no collisions); each
    sphere touches the sole plane at a corner of the box's footprint, inset by its radius, with
    the box pair's friction and softness.
    """
    m = mujoco.MjModel.from_xml_string(xml)
    gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "right_foot")
    hx, hy, hz = m.geom_size[gid]
    cz = m.geom_pos[gid][2]
    sole = cz - hz
    pairs = re.findall(r'<pair name="(\w+)_foot_floor"[^>]*/>', xml)
    if sorted(pairs) != ["left", "right"]:
        raise ValueError(f"expected right/left foot-floor pairs in the model, found {pairs}")
    for side in ("right", "left"):
        geoms = []
        for i, (sx, sy) in enumerate(itertools.product((-1, 1), (-1, 1))):
            pos = f"{sx * (hx - radius):.6g} {sy * (hy - radius):.6g} {sole + radius:.6g}"
            geoms.append(f'<geom name="{side}_sole{i}" type="sphere" size="{radius}" pos="{pos}" mass="0" '
                         f'contype="0" conaffinity="0" group="3"/>')
        xml = re.sub(rf'(<geom name="{side}_foot"[^>]*/>)', lambda mt: mt.group(1) + "".join(geoms), xml, count=1)
    for side in ("right", "left"):
        pair = re.search(rf'<pair name="{side}_foot_floor"([^>]*)/>', xml)
        attrs = re.sub(r'\s(name|geom1|geom2)="[^"]*"', "", pair.group(1))
        new = "".join(f'<pair name="{side}_sole{i}_floor" geom1="floor" geom2="{side}_sole{i}"{attrs}/>'
                      for i in range(4))
        xml = xml.replace(pair.group(0), new)
    return xml
