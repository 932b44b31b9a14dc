"""One episode of a recorded rollout as an MP4, rendered offscreen by MuJoCo.

The episode is replayed from its recorded states (qpos, then `mj_forward`), not simulated again,
in a C-engine copy of the model that carries the episode's physics parameters
(`Task.write_physics`), so the frames show the robot with the limb sizes it had. The camera is the
model's "track" camera, which follows the torso.

Offscreen rendering needs an OpenGL backend (`MUJOCO_GL=egl` or `osmesa` on a headless machine).
mujoco picks the backend when it is first imported, and one that cannot load makes that import
fail; a command line that must go on without a video therefore decides before it imports
bipedjax (evaluate.py does, and then skips the video with the reason). A backend that loads but
cannot make a context fails here, when the renderer is made, and is reported the same way.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Optional, Tuple

import imageio.v2 as imageio
import mujoco

from bipedjax.envs.robot import load_model
from bipedjax.evaluation.rollout import Rollout, physics_params
from bipedjax.envs.task import Task


def render_episode(task: Task, r: Rollout, e: int, path: Path, seconds: float, fps: int,
                   width: int = 640, height: int = 480) -> Tuple[Optional[Path], Optional[str]]:
    """MP4 of the first `seconds` of episode e of `r` at about `fps` frames per second (every
    k-th control step). Returns (path, None), or (None, why) when no renderer could be made."""
    model = load_model(task.config.env)
    task.write_physics(model, physics_params(r.params[e]))
    data = mujoco.MjData(model)
    try:
        renderer = mujoco.Renderer(model, height, width)
    except Exception as err:  # noqa: BLE001 - mujoco.FatalError, AttributeError, ... from the GL layer
        return None, (f"no OpenGL backend for offscreen rendering (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}): "
                      f"{type(err).__name__}: {_first_line(err)[:160]}; set MUJOCO_GL=egl or osmesa")
    stride = max(1, int(round(1.0 / (r.dt * fps))))
    last = min(int(r.length[e]), int(round(seconds / r.dt)))
    print(f"rendering {last // stride + 1} frames of episode {e} to {path} ...", flush=True)
    try:
        with warnings.catch_warnings():
            # imageio-ffmpeg starts ffmpeg with fork + exec, which JAX warns about; that is safe.
            warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called")
            with imageio.get_writer(path, fps=1.0 / (r.dt * stride), codec="libx264", quality=7,
                                    macro_block_size=16) as writer:
                for t in range(0, last + 1, stride):
                    data.qpos[:] = r.qpos[e, t]
                    mujoco.mj_forward(model, data)
                    renderer.update_scene(data, camera="track")
                    writer.append_data(renderer.render())
    finally:
        renderer.close()
    return path, None


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0][:300] if text else type(err).__name__
