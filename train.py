"""Train DDPG or TD3 on the biped: all envs act, step, store and learn inside jit-compiled chunks.

  python train.py                                   # the default run; checkpoint in ckpt/
  python train.py --num-envs 64 --total-steps 200000 --ckpt-dir runs/a --seed 1
  python train.py --algo td3 --policy-delay 2 --target-noise 0.2 --target-noise-clip 0.5
  python train.py --reward r1 --noise gaussian --sigma 0.2 --actor-lr 3e-4
  python train.py --num-seeds 4                     # 4 agents in one program: ckpt/seed_<k>/
  python train.py --eval-interval 100000            # evaluate as it trains; best checkpoint in ckpt/best/
  python train.py --resume ckpt/ --total-steps 4000000   # continue a run (its saved config)
  python train.py --preset paper                    # the paper's settings (bipedjax.config.PAPER)

Training and learner options are flat (--num-envs, --total-steps, --seed, --num-seeds,
--ckpt-dir, --resume, --save-replay, --algo, --noise, --sigma, --actor-lr, --batch-size, ...);
the env, reward and parameter-noise options are nested (--env.episode-seconds, --reward.name,
--randomize.friction-std, ...). --reward NAME is short for --reward.name NAME, and the dotted
names of the flat options work too (--train.num-envs = --num-envs). --preset paper starts from the
paper's settings (DDPG of its Table 1, r3, the MathWorks example's options and reset) instead of
the defaults (`bipedjax.presets`); other flags still apply on top. --algo ddpg|td3|td3c51 picks
the learner; each learner's own options (--policy-delay, --num-atoms, ...) are flat like the rest.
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
FLAT_GROUPS = ("train", "agent", "exploration", "algos")
"""Config groups whose options are flat; their dotted names (--train.num-envs, --algos.td3.policy-delay)
are accepted too."""


class UsageError(Exception):
    """A command-line value that cannot be used (printed as one line)."""


def _expand_aliases(argv: List[str]) -> List[str]:
    out = []
    for arg in argv:
        name, eq, value = arg.partition("=")
        for group in FLAT_GROUPS:
            if name.startswith(f"--{group}."):
                name = "--" + name[len(group) + 3:]
                if group == "algos":  # --algos.<learner>.<option>: the options are flat across learners
                    name = "--" + name[2:].partition(".")[2]
        name = ALIASES.get(name, name)
        out.append(name + eq + value if arg.startswith("--") else arg)
    return out


def _flag_value(argv: List[str], flag: str) -> Optional[str]:
    for i, arg in enumerate(argv):
        if arg == flag and i + 1 < len(argv):
            return argv[i + 1]
        if arg.startswith(flag + "="):
            return arg.split("=", 1)[1]
    return None


def _without_flag(argv: List[str], flag: str) -> List[str]:
    """argv without `flag VALUE` / `flag=VALUE` (a flag train.py reads itself, not tyro)."""
    out, skip = [], False
    for i, arg in enumerate(argv):
        if skip:
            skip = False
        elif arg == flag:
            skip = True
        elif not arg.startswith(flag + "="):
            out.append(arg)
    return out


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
    from bipedjax.config import Config
    from bipedjax.config_io import replace_path
    from bipedjax.presets import PRESETS, preset

    argv = _expand_aliases(argv)
    preset_name = _flag_value(argv, "--preset")
    if "--preset" in argv and preset_name is None:
        raise UsageError(f"--preset needs a name: {', '.join(PRESETS)}")
    argv = _without_flag(argv, "--preset")
    default = Config() if preset_name is None else preset(preset_name)
    resume = _flag_value(argv, "--resume")
    if resume is not None:
        if preset_name is not None:
            raise UsageError("--preset cannot be combined with --resume: a resumed run keeps its saved config")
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
    code = main()
    from bipedjax.checkpoint import exit_process  # imported by main already

    exit_process(code)
