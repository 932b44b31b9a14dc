"""bipedjax: massively parallel DDPG and TD3 for the paper's MuJoCo biped, on MJX.

`bipedjax.BipedEnv` is the batched MJX env (brax `Env`), `bipedjax.config` holds the config
dataclasses and presets, `bipedjax.load_policy(run_dir)` loads a trained actor (imported on
first use, so that `import bipedjax` does not pull in orbax), and `import bipedjax.envs.gym`
registers the MuJoCo C-engine Gymnasium env `bipedjax/Biped-v0`.

The package in areas, each importing only those before it (tests/test_layout.py):
config, envs, agents, runs, evaluation, training, experiments.

Importing bipedjax imports mujoco, which picks its OpenGL backend for offscreen rendering at
that moment (`MUJOCO_GL`): on a machine without a display, bipedjax asks for EGL unless the user
chose a backend, and when the chosen backend cannot load, mujoco is imported with rendering
disabled instead. `GL_IMPORT_ERROR` then says why, and the video (`bipedjax.evaluation.video`) is skipped
with that reason; everything else works the same.
"""

import contextlib as _contextlib
import io as _io
import os as _os
import sys as _sys


def _import_mujoco():
    """Import mujoco; if its GL backend cannot load, import it with rendering disabled. Returns
    why rendering is unavailable, or None."""
    if "mujoco" in _sys.modules:
        return None
    if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
        _os.environ["MUJOCO_GL"] = "egl"
    try:
        import mujoco  # noqa: F401

        return None
    except Exception as err:  # noqa: BLE001 - any failure of the GL backend's import
        chosen = _os.environ.get("MUJOCO_GL", "")
        for name in list(_sys.modules):
            if name.split(".")[0] in ("mujoco", "OpenGL"):
                del _sys.modules[name]
        _os.environ["MUJOCO_GL"] = "disable"
        import mujoco  # noqa: F401

        return f"MUJOCO_GL={chosen!r} could not be loaded ({type(err).__name__}: {str(err)[:120]})"


GL_IMPORT_ERROR = _import_mujoco()

# mujoco.mjx prints a line to stdout when its optional warp backend is absent (always, on a CPU
# machine); import it once here, quietly, before brax or our modules import it.
with _contextlib.redirect_stdout(_io.StringIO()):
    from mujoco import mjx as _mjx  # noqa: F401

from bipedjax import config  # noqa: E402
from bipedjax.envs.env import BipedEnv, State  # noqa: E402

__all__ = ["BipedEnv", "State", "config", "load_policy", "GL_IMPORT_ERROR"]


def __getattr__(name):
    # PEP 562: `bipedjax.load_policy` imports the checkpoint module (orbax) only when asked for.
    if name == "load_policy":
        from bipedjax.runs.checkpoint import load_policy

        return load_policy
    raise AttributeError(f"module 'bipedjax' has no attribute {name!r}")
