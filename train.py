"""Train DDPG or TD3 on the biped: all envs act, step, store and learn inside jit-compiled chunks.

  python train.py                                   # the default run; checkpoint in ckpt/
  python train.py --num-envs 64 --total-steps 200000 --ckpt-dir runs/a --seed 1
  python train.py --algo td3 --policy-delay 2 --target-noise 0.2 --target-noise-clip 0.5
  python train.py --reward r1 --noise gaussian --sigma 0.2 --actor-lr 3e-4
  python train.py --num-seeds 4                     # 4 agents in one program: ckpt/seed_<k>/
  python train.py --eval-interval 100000            # evaluate as it trains; best checkpoint in ckpt/best/
  python train.py --resume ckpt/ --total-steps 4000000   # continue a run (its saved config)

Training and learner options are flat (--num-envs, --total-steps, --seed, --num-seeds,
--ckpt-dir, --resume, --save-replay, --algo, --noise, --sigma, --actor-lr, --batch-size, ...);
the env, reward and parameter-noise options are nested (--env.episode-seconds, --reward.name,
--randomize.friction-std, ...). --reward NAME is short for --reward.name NAME, and the dotted
names of the flat options work too (--train.num-envs = --num-envs).
--total-steps counts agent steps summed over all envs. With --resume DIR the saved run's config
is the default for every option; only total_steps, the log, checkpoint and evaluation settings,
max_to_keep, progress, tensorboard and save_replay may differ (a change of --algo or of any
learning setting is refused), and new checkpoints and logs go to DIR (or to --ckpt-dir, when
given). Bad values are refused before anything compiles, with a one-line message and exit
code 2.
"""

from __future__ import annotations

import contextlib
import io
import sys
from typing import List, Optional

ALIASES = {"--reward": "--reward.name"}
"""Flat names for nested options."""
FLAT_GROUPS = ("train", "agent", "exploration")
"""Config groups whose options are flat; their dotted names (--train.num-envs) are accepted too."""


class UsageError(Exception):
    """A command-line value that cannot be used (printed as one line)."""


def _expand_aliases(argv: List[str]) -> List[str]:
    out = []
    for arg in argv:
        name, eq, value = arg.partition("=")
        for group in FLAT_GROUPS:
            if name.startswith(f"--{group}."):
                name = "--" + name[len(group) + 3:]
        name = ALIASES.get(name, name)
        out.append(name + eq + value if arg.startswith("--") else arg)
    return out


def _resume_dir(argv: List[str]) -> Optional[str]:
    for i, arg in enumerate(argv):
        if arg == "--resume" and i + 1 < len(argv):
            return argv[i + 1]
        if arg.startswith("--resume="):
            return arg.split("=", 1)[1]
    return None


def _one_line(panel: str) -> str:
    """tyro's boxed error message as one line: '<title>: <first paragraph>'."""
    lines = [line.strip().strip("│╭╮╰╯").strip() for line in panel.splitlines()]
    title = ""
    message: List[str] = []
    for line in lines:
        if not line:
            continue
        if not title:
            title = line.strip("─ ").strip() or "error"
            continue
        if set(line) <= set("─ "):
            if message:
                break
            continue
        message.append(line)
    text = " ".join(message)
    if not text:
        return title.lower()
    return text if text.lower().startswith(title.lower()) else f"{title.lower()}: {text}"


def parse_config(argv: List[str]):
    """The validated Config from the command line (UsageError on a bad value)."""
    import tyro

    from bipedjax.checkpoint import load_config
    from bipedjax.config import Config, replace_path

    argv = _expand_aliases(argv)
    default = Config()
    resume = _resume_dir(argv)
    if resume is not None:
        default = replace_path(replace_path(load_config(resume), "train.resume", resume), "train.ckpt_dir", resume)
    captured = io.StringIO()
    try:
        with contextlib.redirect_stderr(captured):
            config = tyro.cli(Config, args=argv, default=default, description=__doc__)
    except SystemExit as exit_:
        if exit_.code in (0, None):
            raise
        raise UsageError(_one_line(captured.getvalue())) from None
    if config.train.resume is not None and config.train.resume != resume:
        raise UsageError("--resume must be given as a flag value, e.g. --resume ckpt/")
    return config.validate()


def main(argv: Optional[List[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    import bipedjax  # noqa: F401  (quiets mujoco.mjx's import-time notice)
    from bipedjax.checkpoint import CheckpointError
    from bipedjax.config import ConfigError

    try:
        config = parse_config(argv)
        from bipedjax.trainer import run

        run(config)
    except (UsageError, ConfigError, CheckpointError) as err:
        print(f"train.py: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
