"""bipedjax: massively parallel DDPG and TD3 for the paper's MuJoCo biped, on MJX.

`bipedjax.BipedEnv` is the batched MJX env (brax `Env`), `bipedjax.config` holds the config
dataclasses, `bipedjax.load_policy(run_dir)` loads a trained actor (imported on first use, so
that `import bipedjax` does not pull in orbax), and `import bipedjax.gym` registers the MuJoCo
C-engine Gymnasium env `bipedjax/Biped-v0`.
"""

import contextlib as _contextlib
import io as _io

# mujoco.mjx prints a line to stdout when its optional warp backend is absent (always, on a CPU
# machine); import it once here, quietly, before brax or our modules import it.
with _contextlib.redirect_stdout(_io.StringIO()):
    from mujoco import mjx as _mjx  # noqa: F401

from bipedjax import config
from bipedjax.env import BipedEnv, State

__all__ = ["BipedEnv", "State", "config", "load_policy"]


def __getattr__(name):
    # PEP 562: `bipedjax.load_policy` imports the checkpoint module (orbax) only when asked for.
    if name == "load_policy":
        from bipedjax.checkpoint import load_policy

        return load_policy
    raise AttributeError(f"module 'bipedjax' has no attribute {name!r}")
