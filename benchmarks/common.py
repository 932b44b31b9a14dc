"""Shared pieces of the benchmarks: the benchmark config, compile and call timing, machine and
version records, table formatting.

  bench_config(settings, base)   every benchmark's Config: the defaults (or `base`) with dotted
                                 paths set, validated; QUICK_TRAINING: the --quick training run's
  compile_timed(jitted, *args)   -> Compiled(program, seconds): one timed trace + lower + compile
  time_interleaved(thunks, n)    wall seconds per call of each thunk, in interleaved rounds

Every figure is a median of >= 3 timed repeats taken after a warm-up call (which pays the
compile), each repeat ending in `jax.block_until_ready`. Lines that are compared with each other
are timed in interleaved rounds (A, B, C, A, B, C, ...), so that load from other processes on a
shared machine falls on all of them alike and their ratio stays meaningful.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, NamedTuple, Optional, Sequence

import psutil

REPO = Path(__file__).resolve().parent.parent

# mujoco.mjx prints a line when its optional warp backend is absent; bipedjax imports it quietly.
with contextlib.redirect_stdout(io.StringIO()):
    import bipedjax  # noqa: F401

import jax  # noqa: E402  (after bipedjax: see above)

from bipedjax.config import Config  # noqa: E402
from bipedjax.config.io import replace_path  # noqa: E402

RESULTS = REPO / "benchmarks" / "results"
"""The committed results, one folder per script (`results_dir`)."""


def results_dir(script: str) -> Path:
    """Where a script's full run writes by default: benchmarks/results/<script>/ (--quick writes
    nothing unless told where)."""
    return RESULTS / script

QUICK_NUM_ENVS = (16,)
"""--quick batch sizes (env_sps.py, train_sps.py, run.py): one small batch, the same in every part
of `run.py --quick`, so that its parts run each other's compiled programs instead of compiling
their own (the training part times the physics part's env program, our learner's peer entry
trains on the training part's program, the memory part's train.py loads it from the compilation
cache)."""
QUICK_STEPS_PER_CALL = 4
"""--quick agent steps per timed call: the physics part's scan of env steps and the training
part's chunk iterations, equal for the same reason."""
QUICK_REPLAY_CAPACITY = 4096
"""--quick replay capacity (train_sps.py, peers.py, run.py's memory part; studies/learner_speed)."""
QUICK_TRAINING: Dict[str, Any] = {
    "train.num_envs": QUICK_NUM_ENVS[0],
    "train.chunk_iterations": QUICK_STEPS_PER_CALL,
    "train.warmup_steps": 0,
    "train.replay_capacity": QUICK_REPLAY_CAPACITY,
}
"""The --quick training run, as `bench_config` settings: one small batch, short chunks, no warm-up
(every timed iteration learns), a small buffer. train_sps.py --quick, studies/learner_speed --quick and
peers.py --quick train at it, and run.py --quick's memory part passes the same settings to
train.py (`train_args`), so that its child runs the very program the training part compiled (to be
loaded from the compilation cache: `run.short_training_args` says why it is not yet)."""


# ---------------------------------------------------------------------------------------------
# The benchmark config
# ---------------------------------------------------------------------------------------------
def bench_config(settings: Mapping[str, Any] = (), base: Optional[Config] = None) -> Config:
    """The benchmarks' one config builder: `base` (default `Config()`, the package's defaults:
    TD3 today) with each dotted path of `settings` set (`{"train.num_envs": 256, ...}`; a None
    value leaves that field as it is, a list becomes a tuple), validated.

    Every benchmark builds its configs here, so that a benchmark runs the defaults but for what
    it names."""
    cfg = Config() if base is None else base
    for path, value in dict(settings).items():
        if value is not None:
            cfg = replace_path(cfg, path, tuple(value) if isinstance(value, list) else value)
    return cfg.validate()


def train_args(settings: Mapping[str, Any]) -> List[str]:
    """`bench_config` settings as train.py flags (`{"train.num_envs": 16}` -> `--train.num-envs 16`)."""
    out: List[str] = []
    for path, value in settings.items():
        if value is not None:
            out += [f"--{path.replace('_', '-')}", str(value)]
    return out


# ---------------------------------------------------------------------------------------------
# Timing
# ---------------------------------------------------------------------------------------------
class Compiled(NamedTuple):
    """A compiled program and the seconds its trace, lowering and compile took."""

    program: Any  # jax.stages.Compiled: call it with arguments shaped like the ones it was built for
    seconds: float


def compile_timed(jitted, *args) -> Compiled:
    """Trace, lower and compile `jitted` (a `jax.jit` function) for these arguments, timed.

    The benchmarks' one compile timer: every compile second they report comes from here. A fresh
    `jax.jit` object always traces and compiles anew (JAX's in-memory caches are keyed on the jit
    object); a persistent compilation cache, when one is configured (`jax_compilation_cache_dir`,
    recorded in env_sps.settings), shortens it.
    """
    start = time.perf_counter()
    program = jitted.lower(*args).compile()
    return Compiled(program, time.perf_counter() - start)


def time_interleaved(fns: Mapping[str, Callable[[], object]], repeats: int, warmup: int = 1) -> Dict[str, List[float]]:
    """Wall seconds per call of each thunk, timed in interleaved rounds after `warmup` untimed calls.

    Each thunk must return what it computed (a pytree of arrays, or None for host-side work);
    the timer stops after `jax.block_until_ready` on it.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    for fn in fns.values():
        for _ in range(warmup):
            jax.block_until_ready(fn())
    seconds: Dict[str, List[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            jax.block_until_ready(fn())
            seconds[name].append(time.perf_counter() - start)
    return seconds


def median(values: Sequence[float]) -> float:
    return float(statistics.median(values))


def spread(values: Sequence[float]) -> float:
    """Relative spread (max - min) / median of repeated timings: a noise indicator."""
    m = median(values)
    return float((max(values) - min(values)) / m) if m > 0 else 0.0


def machine_info() -> Dict[str, object]:
    """What the figures were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mem_gib = round(psutil.virtual_memory().total / 2**30, 1)
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "memory_gib": mem_gib,
        "system": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "jax_devices": [str(d) for d in jax.devices()],
        "load_average_at_start": load,
    }


def versions() -> Dict[str, str]:
    out = {}
    for pkg in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "brax", "flax", "optax", "numpy",
                "torch", "stable-baselines3", "gymnasium"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                                text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        out["bipedjax_commit"] = commit + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def write_json(path: str | os.PathLike, payload: Mapping) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=2, sort_keys=False) + "\n")


def write_outputs(tag: str, result: Mapping, text: str, json_path: Optional[str], md_path: Optional[str]) -> None:
    """Print a benchmark's Markdown and write it and its JSON where asked (`--json`, `--md`)."""
    print(text)
    if json_path:
        write_json(json_path, result)
        log(f"[{tag}] wrote {json_path}")
    if md_path:
        Path(md_path).parent.mkdir(parents=True, exist_ok=True)
        Path(md_path).write_text(text + "\n")
        log(f"[{tag}] wrote {md_path}")


def random_transitions(rows: int, seed: int = 0):
    """`rows` random transitions of the biped's shapes (a stand-in replay for timing updates)."""
    import jax.numpy as jnp

    from bipedjax.agents.replay import Transition
    from bipedjax.envs.robot import ACTION_SIZE
    from bipedjax.envs.task import OBS_SIZE

    k = jax.random.split(jax.random.PRNGKey(seed), 4)
    return Transition(obs=jax.random.normal(k[0], (rows, OBS_SIZE)),
                      action=jax.random.uniform(k[1], (rows, ACTION_SIZE), minval=-1.0, maxval=1.0),
                      reward=jax.random.normal(k[2], (rows,)), next_obs=jax.random.normal(k[3], (rows, OBS_SIZE)),
                      done=jnp.zeros((rows,)))


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub Markdown table; floats are printed with thousands separators or 2-3 digits."""

    def fmt(v):
        if v is None:
            return "–"
        if isinstance(v, float):
            if abs(v) >= 100:
                return f"{v:,.0f}"
            if abs(v) >= 10:
                return f"{v:.1f}"
            return f"{v:.3g}" if abs(v) < 1 else f"{v:.2f}"
        if isinstance(v, int):
            return f"{v:,}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---:" for _ in header) + "|"]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def log(*args) -> None:
    print(*args, file=sys.stderr, flush=True)
