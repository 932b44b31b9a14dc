"""Train DDPG or TD3 on the biped: all envs act, step, store and learn inside jit-compiled chunks.

  python train.py                                   # the default run (the machine's devices: --devices auto); ckpt/
  python train.py --preset paper                    # the paper's settings (DDPG of its Table 1, r3 as printed)
  python train.py --num-envs 64 --total-steps 200000 --ckpt-dir runs/a --seed 1
  python train.py --algo ddpg                       # or td3 (the default), td3c51
  python train.py --reward r1 --reward-scales yaw_sq=-1 feet_air_time=5   # a named reward, its scales changed
  python train.py --randomize.stds friction=0.3 mass=0.1   # parameter noise: a std per kind (none: no values)
  python train.py --num-seeds 4                     # 4 agents in one program: ckpt/seed_<k>/
  python train.py --resume ckpt/ --total-steps 4000000   # continue a run with its saved config
  python train.py --devices 1                       # the one-device program
  python train.py --devices auto --parallel data    # envs, replay and minibatches split over the devices

Training and learner options are flat (--num-envs, --total-steps, --seed, --algo, --actor-lr,
--sigma, ...); the env, reward and parameter-noise options are nested (--env.episode-seconds,
--reward.name, --randomize.stds, ...). --reward NAME is short for --reward.name NAME, and
--reward-scales TERM=VALUE ... sets reward.scales (the terms: bipedjax.config.reward.TERM_NAMES).
--preset NAME starts from a named configuration (bipedjax.config.presets: default, paper,
default-2026-12-17) instead
of the defaults; other flags apply on top. --devices N|auto spreads the run over N devices (on a
CPU host: N XLA host devices, set here before jax starts; auto, the default here: one per
physical core, or every GPU) and --parallel data|seeds|pipeline|auto says how; a resume takes
them from this command line, not from the saved run.
--distributed joins a run of several processes (hosts) through jax.distributed.initialize:
--coordinator HOST:PORT, --num-processes N and --process-id I, or the variables
JAX_COORDINATOR_ADDRESS, JAX_NUM_PROCESSES and JAX_PROCESS_ID, or a SLURM job's own (see
docs/devices.md); every process runs the same command, process 0 writes the logs and evaluations.
--total-steps counts agent steps summed over all envs. With --resume DIR the saved run's config
is the default for every option; only the host's settings (budget, logs, checkpoints,
evaluation, progress), the layout, the learning-rate schedule and the TD target's bound may
differ, and new checkpoints and logs go to DIR (or to --ckpt-dir, when given). Bad values are
refused before anything compiles, with a one-line message and exit code 2.
"""

from __future__ import annotations

import contextlib
import io
import sys
from typing import List, NamedTuple, Optional

CLI_DEFAULTS = {"train.devices": "auto"}
"""Where train.py's defaults differ from the library's `Config()`: the run spreads over this
machine's devices (one XLA host device per physical core on a CPU host, every GPU), laid out as
`--parallel auto` says; on a 2-core CPU the actor/learner pipeline (benchmarks/results/modes/).
`--devices 1` runs the one-device program."""
ALIASES = {"--reward": "--reward.name", "--reward-scales": "--reward.scales"}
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

    from bipedjax.config import LAYOUT_FIELDS, Config, TrainConfig
    from bipedjax.config.io import replace_paths
    from bipedjax.config.presets import PRESETS, preset
    from bipedjax.runs.checkpoint import load_config

    argv = _expand_aliases(argv)
    preset_name = _flag_value(argv, "--preset")
    if "--preset" in argv and preset_name is None:
        raise UsageError(f"--preset needs a name: {', '.join(PRESETS)}")
    argv = _without_flag(argv, "--preset")
    default = replace_paths(preset("default" if preset_name is None else preset_name), CLI_DEFAULTS)
    resume = _flag_value(argv, "--resume")
    if resume is not None:
        if preset_name is not None:
            raise UsageError("--preset cannot be combined with --resume: a resumed run keeps its saved config")
        # The saved config is the default for everything but how this process runs: --devices and
        # --parallel are this command line's (a resume may run on another device count).
        layout = {**{f"train.{name}": getattr(TrainConfig(), name) for name in LAYOUT_FIELDS}, **CLI_DEFAULTS}
        default = replace_paths(load_config(resume), {"train.resume": resume, "train.ckpt_dir": resume, **layout})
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
    explore, base = config.exploration, default.exploration
    if explore.env_sigma_range and explore.sigma != base.sigma and explore.env_sigma_range == base.env_sigma_range:
        # with mixed exploration sigma cancels out of every env's std: refused, not ignored
        raise UsageError(f"--exploration.sigma {explore.sigma:g} changes nothing while exploration.env_sigma_range "
                         f"{explore.env_sigma_range} gives each env its noise std (mixed exploration, the default): "
                         "set the range (--env-sigma-range LOW HIGH), or give it no values for one sigma in every "
                         "env (--env-sigma-range)")
    return config.validate()


PROCESS_FLAGS = ("--coordinator", "--num-processes", "--process-id")
"""train.py's own flags of a distributed run (with the bare --distributed), not config fields:
they say how this process joins the others, not what the run learns."""


class Processes(NamedTuple):
    coordinator: Optional[str]
    num_processes: Optional[int]
    process_id: Optional[int]


def process_flags(argv: List[str]):
    """(argv without the distributed flags, Processes or None when --distributed is absent)."""
    values = {flag: _flag_value(argv, flag) for flag in PROCESS_FLAGS}
    rest = [a for a in argv if a != "--distributed"]
    for flag in PROCESS_FLAGS:
        rest = _without_flag(rest, flag)
    if "--distributed" not in argv:
        given = [f for f in PROCESS_FLAGS if values[f] is not None]
        if given:
            raise UsageError(f"{given[0]} is a flag of a distributed run: add --distributed")
        return rest, None
    numbers = {}
    for flag in ("--num-processes", "--process-id"):
        value = values[flag]
        if value is not None and not (value.isdigit() and (int(value) >= 1 or flag == "--process-id")):
            raise UsageError(f"{flag} must be a {'positive' if flag == '--num-processes' else 'non-negative'} "
                             f"integer, got {value!r}")
        numbers[flag] = None if value is None else int(value)
    return rest, Processes(values["--coordinator"], numbers["--num-processes"], numbers["--process-id"])


def host_devices(argv: List[str], processes: Optional[Processes] = None) -> None:
    """Give this process the XLA host (CPU) devices `--devices` asks for, before anything starts
    jax's backend (`bipedjax.training.devices.set_host_devices`; auto: one per physical core; in a
    distributed run N counts every process's devices, so each gets N / processes). A value that
    is not a count is left to the parser's one-line error."""
    from bipedjax.training import devices

    value = _flag_value(_expand_aliases(argv), "--devices")
    if value is None:
        value = str(CLI_DEFAULTS["train.devices"])
    if not (value == "auto" or (value.isdigit() and int(value) >= 1)):
        return
    count = devices.host_device_count("auto" if value == "auto" else int(value))
    if processes is not None and value != "auto":
        total = devices.process_count_hint(processes.num_processes)
        if total is None:
            raise UsageError("--devices N in a distributed run needs the process count: --num-processes, "
                             "JAX_NUM_PROCESSES or SLURM_NTASKS (or --devices auto)")
        if count % total:
            raise UsageError(f"--devices {count} must be a multiple of the {total} processes of the distributed run")
        count //= total
    if not devices.backend_started():  # else (train.main called in-process) the layout check reports a mismatch
        devices.set_host_devices(count)


def main(argv: Optional[List[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    import bipedjax  # noqa: F401  (quiets mujoco.mjx's import-time notice)

    from bipedjax.config import ConfigError
    from bipedjax.runs.checkpoint import CheckpointError

    try:
        argv, processes = process_flags(argv)
        host_devices(argv, processes)
        if processes is not None:
            from bipedjax.training import devices

            try:
                devices.distributed_init(*processes)
            except Exception as err:  # jax raises several kinds (no coordinator, a timeout, a bad address)
                raise UsageError(f"--distributed: could not join the run ({type(err).__name__}: "
                                 f"{str(err).strip().splitlines()[0][:300] if str(err).strip() else ''})") from err
        config = parse_config(argv)
        from bipedjax.training.trainer import run

        run(config)
    except (UsageError, ConfigError, CheckpointError) as err:
        print(f"train.py: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    code = main()
    from bipedjax.runs.checkpoint import exit_process  # imported by main already

    exit_process(code)
