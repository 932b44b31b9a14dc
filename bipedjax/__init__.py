"""bipedjax: massively parallel DDPG for the paper's MuJoCo biped, on MJX.

`bipedjax.BipedEnv` is the batched MJX env (brax `Env`), `bipedjax.config` holds the config
dataclasses.
"""

import contextlib as _contextlib
import io as _io

# mujoco.mjx prints a line to stdout when its optional warp backend is absent (always, on a CPU
# machine); import it once here, quietly, before brax or our modules import it.
with _contextlib.redirect_stdout(_io.StringIO()):
    from mujoco import mjx as _mjx  # noqa: F401

from bipedjax import config
from bipedjax.env import BipedEnv, State
from bipedjax.checkpoint import load_policy
from bipedjax import gym as _gym  # noqa: F401, E402 - registers "bipedjax/Biped-v0" with Gymnasium

__all__ = ["BipedEnv", "State", "config", "load_policy"]
