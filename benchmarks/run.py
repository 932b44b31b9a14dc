"""The benchmark: physics, compile, memory, training and peers, in one run, with table and plots.

    python benchmarks/run.py                         # full run (<= 30 min), results in benchmarks/results/run/
    python benchmarks/run.py --quick --json /tmp/b.json --out /tmp/b   # everything small
    python benchmarks/run.py --parts physics compile # some parts only

Parts:
  physics   physics steps/s of bare batched `mjx.step`, the full env step, MuJoCo C
            single-threaded (an `mj_step` loop from Python, as a Gymnasium env steps it) and
            MuJoCo C via `mujoco.rollout` on all cores, for num_envs 1 ... 4096 (powers of 4), on
            the same model, solver settings and random actions (see env_sps.py for how), and the
            ratio of each to MuJoCo C. The lines of one batch size are timed interleaved.
  compile   seconds to trace and compile `jax.jit(jax.vmap(env.step))` (and the training chunk,
            from the training part) from scratch.
  memory    peak resident memory of a short default training run (`train.py` in a child
            process) and the replay buffer's bytes.
  training  agent steps/s and updates/s of training (`bipedjax.training.program`'s chunk at the default
            config: the default learner, TD3 today), from benchmarks/train_sps.py.
  peers     our trainer at the default config (`bipedjax_td3`: named after the default
            learner), brax's SAC on our MJX env; Stable-Baselines3 DDPG and TD3 on
            `bipedjax/Biped-v0` (the `peers` extra; skipped with a message when it is not
            installed). See peers.py.

Every figure is measured after a warm-up compile with `block_until_ready`, as the median of
>= 3 repeats; every comparison is a ratio of figures taken in the same run. The machine, the
versions and the settings go into the JSON next to the figures; figures vary by machine, and on
a machine shared with other jobs by the minute (each line's `spread` says how much).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any, Callable, Dict, List, NamedTuple, Optional, Sequence

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import common  # noqa: E402
import env_sps  # noqa: E402
import peers  # noqa: E402
import train_sps  # noqa: E402
from common import QUICK_NUM_ENVS, QUICK_STEPS_PER_CALL  # noqa: E402

import jax  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import bipedjax  # noqa: E402
from bipedjax.training import program  # noqa: E402

PARTS = ("physics", "compile", "memory", "training", "peers")
FULL_NUM_ENVS = (1, 4, 16, 64, 256, 1024, 4096)
RESULTS_DIR = common.results_dir("run")


# ---------------------------------------------------------------------------------------------
# physics
# ---------------------------------------------------------------------------------------------
class Physics(NamedTuple):
    """The physics part: its rows (JSON data) and the last batch's compiled env program."""

    rows: List[Dict[str, Any]]
    env_program: Optional[env_sps.EnvProgram]


def run_physics(env: bipedjax.BipedEnv, num_envs: Sequence[int], steps: int, repeats: int) -> Physics:
    rows = []
    env_program = None
    lines = env_sps.Lines(bare_mjx=True, env=True, mujoco_c=True, mj_step=True)
    for n in num_envs:
        common.log(f"[physics] num_envs {n} ...")
        row, env_program = env_sps.measure_batch(env, n, steps, repeats, lines)
        c1 = row["mujoco_c_1thread_physics_sps"]
        for name in ("bare_mjx", "env", "mujoco_c"):
            row[f"{name}_over_mujoco_c_1thread"] = row[f"{name}_physics_sps"] / c1
        rows.append(row)
        common.log(f"[physics]   bare {row['bare_mjx_physics_sps']:,.0f}  env {row['env_physics_sps']:,.0f}  "
                   f"C-1thread {c1:,.0f}  C-rollout {row['mujoco_c_physics_sps']:,.0f} physics steps/s")
    return Physics(rows, env_program)


# ---------------------------------------------------------------------------------------------
# compile
# ---------------------------------------------------------------------------------------------
def run_compile(env: bipedjax.BipedEnv, num_envs: int, repeats: int) -> Dict[str, Any]:
    """Seconds to trace + compile the env step `jax.jit(jax.vmap(env.step))`, a fresh jit each time."""
    states = env_sps.standing_states(env, num_envs)
    actions = env_sps.random_actions(num_envs, 1)[0]
    env_s = []
    for _ in range(repeats):
        _, s = common.compile_timed(jax.jit(jax.vmap(env.step)), states, actions)
        env_s.append(s)
    return {"num_envs": num_envs, "repeats": repeats, "env_step_s": common.median(env_s), "env_step_s_all": env_s}


def training_compile(result: Dict[str, Any]) -> Dict[str, Any]:
    """The training chunk's compile seconds, from the training part's rows (one per num_envs)."""
    training = result.get("training")
    rows = training.get("rows") if isinstance(training, dict) else None
    if not rows:
        return {"training_chunk": "skipped: the training part did not run"}
    secs = [r["train_compile_s"] for r in rows]
    return {"training_chunk_s": common.median(secs), "training_chunk_s_all": secs,
            "training_chunk_num_envs": [r["num_envs"] for r in rows],
            "training_chunk_iterations": rows[0].get("iterations"),
            "training_chunk_source": "benchmarks/train_sps.py, one fresh compile per num_envs"}


def quick_compile(result: Dict[str, Any]) -> Dict[str, Any]:
    """--quick: compile figures measured by the other parts instead of compiling again."""
    rows = result.get("physics")
    if not isinstance(rows, list):
        return run_compile(bipedjax.BipedEnv(common.bench_config()), QUICK_NUM_ENVS[0], 1)
    r = rows[-1]
    return {"num_envs": r["num_envs"], "repeats": 1, "env_step_s": r["env_compile_s"],
            "env_step_s_all": [r["env_compile_s"]],
            "source": "the physics part's env chunk (a lax.scan of env steps)"}


# ---------------------------------------------------------------------------------------------
# memory
# ---------------------------------------------------------------------------------------------
TRAIN_PY = common.REPO / "train.py"
_RSS_WRAPPER = (
    "import resource, subprocess, sys\n"
    "p = subprocess.run(sys.argv[1:])\n"
    "print('MAXRSS_KIB', resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, p.returncode)\n"
)


class MemoryRun:
    """Peak RSS of `train.py` (default config, a short step budget) in a child process of its own,
    and the replay buffer's bytes at the default config. `start()` launches the child, `result()`
    waits for it: --quick overlaps it with the other parts (its figure does not depend on load).
    `env`: the child's environment variables (default: this process's)."""

    def __init__(self, quick: bool, timeout_s: float, env: Optional[Dict[str, str]] = None):
        self.quick, self.timeout_s, self.env = quick, timeout_s, env
        self.proc: Optional[subprocess.Popen] = None
        self.args = short_training_args(quick)

    def start(self) -> "MemoryRun":
        self.tmp = tempfile.TemporaryDirectory()
        cmd = [sys.executable, "-c", _RSS_WRAPPER, sys.executable, str(TRAIN_PY), *self.args,
               "--train.ckpt-dir", os.path.join(self.tmp.name, "run")]
        self.started = time.perf_counter()
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     cwd=self.tmp.name, env=self.env)
        return self

    def result(self) -> Dict[str, Any]:
        """The child's peak RSS (or why there is none), then the replay buffer's bytes."""
        return {**self._peak_rss(), **replay_figures()}

    def _peak_rss(self) -> Dict[str, Any]:
        try:
            stdout, stderr = self.proc.communicate(timeout=max(1.0, self.timeout_s - (time.perf_counter() - self.started)))
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.communicate()
            return {"peak_rss": f"failed: train.py ran past {self.timeout_s:.0f} s"}
        finally:
            wall = time.perf_counter() - self.started
            self.tmp.cleanup()
        line = [l for l in stdout.splitlines() if l.startswith("MAXRSS_KIB")]
        if not line or line[-1].split()[2] != "0":
            code = line[-1].split()[2] if line else "?"
            return {"peak_rss": f"failed: train.py exited with {code}: {stderr[-800:]}"}
        return {"peak_rss_bytes": int(line[-1].split()[1]) * 1024, "train_args": self.args, "train_wall_s": wall}


def replay_figures() -> Dict[str, Any]:
    """The replay buffer's bytes at the default config (the training program's buffer, not
    allocated): bytes per transition x capacity x seeds."""
    cfg = common.bench_config()
    buffer = program.make_train(cfg).buffer
    return {"replay_bytes": int(buffer.nbytes) * cfg.train.num_seeds,
            "replay_bytes_per_transition": int(buffer.bytes_per_transition),
            "replay_capacity": int(buffer.capacity)}


def short_training_args(quick: bool) -> List[str]:
    """A short run at the default config: warm-up and two learning chunks (the replay buffer is
    allocated in full at the start, so the run's memory is reached early). --quick: two chunks of
    the training part's quick program (same batch, chunk length, no warm-up, small buffer), on one
    device: train.py's default (--devices auto) on a 2-core host is the 2-device pipeline, two
    other programs to compile. The child is meant to load the training part's program from the
    compilation cache (see main) but does not yet: with the same config, train.py's jitted
    programs (the trainer's) get other cache keys than train_sps's (`program.make_train`'s), so
    the child compiles its own."""
    if quick:
        t = common.bench_config(common.QUICK_TRAINING).train
        return [*common.train_args(common.QUICK_TRAINING), "--train.total-steps", str(2 * t.num_envs * t.chunk_iterations),
                "--devices", "1", "--no-progress", "--no-tensorboard"]
    t = common.bench_config().train
    total = t.warmup_steps + 2 * t.num_envs * t.chunk_iterations
    return ["--train.total-steps", str(total), "--no-progress"]


# ---------------------------------------------------------------------------------------------
# training and peers
# ---------------------------------------------------------------------------------------------
TRAINING_NUM_ENVS = (64, 256, 1024, 4096)


def run_training(quick: bool, env_program: Optional[env_sps.EnvProgram] = None) -> train_sps.Benchmark:
    """benchmarks/train_sps.py: training vs env-only agent steps/s, per num_envs at the default
    updates per step; the ratio is the physics share of training time. `env_program`: the
    physics part's compiled env program (see train_sps.measure). Returns the result and the
    last row's compiled training program."""
    if quick:
        return train_sps.benchmark(quick=True, env_program=env_program)
    return train_sps.benchmark(quick=False, num_envs=TRAINING_NUM_ENVS)


class PeersChild:
    """--quick: brax SAC and SB3 in a child process of their own (`peers.py --quick --only
    ...`), started first and run alongside the other parts, as the memory part's train.py is.
    Most of a quick run is single-threaded XLA compilation, so on a 2-core machine two processes
    compiling side by side take about the time of one. Our trainer (`peers.OURS`) trains in this
    process, on the training part's compiled program (see run_peers); with that split both
    processes end at about the same time."""

    names = ("brax_sac", "sb3_ddpg", "sb3_td3")

    def __init__(self, timeout_s: float):
        self.timeout_s = timeout_s
        self.tmp = tempfile.TemporaryDirectory()
        self.json = os.path.join(self.tmp.name, "peers.json")
        self.log_path = os.path.join(self.tmp.name, "peers.log")
        cmd = [sys.executable, str(Path(__file__).resolve().parent / "peers.py"), "--quick", "--only", *self.names,
               "--json", self.json]
        self.log = open(self.log_path, "w")
        self.started = time.perf_counter()
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=self.log, cwd=self.tmp.name)

    def result(self) -> Dict[str, Any]:
        """The child's entry per peer; each peer 'failed: ...' with the child's last words when
        it did not finish."""
        try:
            self.proc.wait(timeout=max(1.0, self.timeout_s - (time.perf_counter() - self.started)))
            why = None if self.proc.returncode == 0 else f"peers.py exited with {self.proc.returncode}"
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            why = f"peers.py ran past {self.timeout_s:.0f} s"
        finally:
            self.log.close()
            log = Path(self.log_path).read_text()
        sys.stderr.write(log)  # the child's progress lines, after the fact
        try:
            out = json.loads(Path(self.json).read_text())["peers"] if why is None else {}
        except (OSError, ValueError, KeyError) as err:
            why = f"peers.py wrote no readable JSON ({type(err).__name__}: {err})"
            out = {}
        self.tmp.cleanup()
        tail = log.strip().splitlines()[-1:] or [""]
        return {n: out.get(n, {"failed": f"{why}: {tail[0][-300:]}"}) for n in self.names}


def run_peers(quick: bool, prepared: Optional[train_sps.TrainProgram] = None,
              child: Optional[PeersChild] = None) -> Dict[str, Any]:
    """`prepared`: a compiled training program for our trainer (see peers.bipedjax_td3)."""
    if child is None:
        return peers.run(quick=quick, prepared=prepared)
    here = [n for n in peers.PEERS if n not in child.names]
    out = peers.run(quick=quick, which=here, prepared=prepared)
    out.update(child.result())
    out["markdown"] = peers.markdown(out)
    return out


# ---------------------------------------------------------------------------------------------
# output
# ---------------------------------------------------------------------------------------------
def markdown(result: Dict[str, Any]) -> str:
    m = result["machine"]
    v = result["versions"]
    s = result.get("settings", {})
    out = [f"# bipedjax benchmark{' (quick)' if result.get('quick') else ''}", "",
           f"Machine: {m['cpu']}, {m['usable_cores']} cores, {m['memory_gib']} GiB; {m['system']}; "
           f"load average at start {m['load_average_at_start']}. "
           f"jax {v.get('jax')}, mujoco {v.get('mujoco')}, mujoco-mjx {v.get('mujoco-mjx')}, brax {v.get('brax')}. "
           f"Figures vary by machine (and on a shared machine by the minute).", ""]
    if s:
        out += [f"Settings: Newton solver, {s['solver_iterations']} iterations, {s['solver_ls_iterations']} line-search "
                f"iterations, {s['integrator']}, dt {s['physics_dt']} s, {s['substeps']} physics steps per agent "
                f"step, {s['contact_pairs']} foot-floor pairs; {s['steps_per_call']} agent steps per timed call, "
                f"median of {s['repeats']} interleaved rounds.", ""]
    rows = result.get("physics")
    if isinstance(rows, list):
        out += ["## Physics steps/s", "",
                common.markdown_table(
                    ["num_envs", "bare mjx.step", "env step", "env agent steps/s", "MuJoCo C 1 thread",
                     f"MuJoCo C rollout ({rows[0].get('mujoco_c_threads')} thr)", "env / bare (time)",
                     "bare / C rollout", "env / C rollout", "env / C 1 thread"],
                    [[r["num_envs"], r["bare_mjx_physics_sps"], r["env_physics_sps"], r["env_agent_sps"],
                      r["mujoco_c_1thread_physics_sps"], r["mujoco_c_physics_sps"], r["env_over_bare_time"],
                      r["bare_mjx_over_mujoco_c"], r["env_over_mujoco_c"], r["env_over_mujoco_c_1thread"]]
                     for r in rows]), ""]
    c = result.get("compile")
    if isinstance(c, dict):
        out += ["## Compile", "", f"- env step (`jax.jit(jax.vmap(env.step))`, {c['num_envs']} envs): "
                f"{c['env_step_s']:.1f} s (median of {c['repeats']})"]
        if "training_chunk_s" in c:
            out.append(f"- training chunk ({c['training_chunk_iterations']} iterations; num_envs "
                       f"{', '.join(map(str, c['training_chunk_num_envs']))}): {c['training_chunk_s']:.1f} s (median; "
                       f"each {', '.join(f'{x:.0f}' for x in c['training_chunk_s_all'])} s)")
        else:
            out.append(f"- training chunk: {c.get('training_chunk')}")
        out.append("")
    mem = result.get("memory")
    if isinstance(mem, dict):
        out += ["## Memory", ""]
        if "peak_rss_bytes" in mem:
            out.append(f"- peak RSS of `train.py {' '.join(mem['train_args'])}`: {mem['peak_rss_bytes'] / 2**20:,.0f} MiB")
        else:
            out.append(f"- peak RSS: {mem.get('peak_rss')}")
        if "replay_bytes" in mem:
            out.append(f"- replay buffer at the default config: {mem['replay_bytes'] / 2**20:,.1f} MiB "
                       f"({mem['replay_bytes_per_transition']} bytes per transition)")
        else:
            out.append(f"- replay buffer: {mem.get('replay')}")
        out.append("")
    t = result.get("training")
    if isinstance(t, dict) and t.get("rows"):
        algo = f"{t['default_algo'].upper()}, " if t.get("default_algo") else ""
        out += [f"## Training ({algo}default config)", "",
                "Agent steps/s of the trainer's chunk (act, step, store, learn) against the env alone on "
                "random actions, timed interleaved; the ratio train/env is the physics share of training time.", "",
                common.markdown_table(
                    ["num_envs", "updates/step", "env alone steps/s", "training steps/s", "updates/s",
                     "train / env", "compile s (train)"],
                    [[r["num_envs"], r["updates_per_step"], r["env_sps"], r["train_sps"], r["updates_per_s"],
                      r["ratio"], r["train_compile_s"]] for r in t["rows"]]), ""]
    for part in (("training",) if not (isinstance(t, dict) and t.get("rows")) else ()) + ("peers",):
        p = result.get(part)
        if isinstance(p, dict):
            out += [f"## {part.capitalize()}", ""]
            if "markdown" in p:
                out += [p["markdown"], ""]
            else:
                out += [f"- {k}: {v}" for k, v in p.items() if not isinstance(v, (list, dict))] + [""]
    errors = result.get("errors")
    if errors:
        out += ["## Errors", ""] + [f"- {k}: {v}" for k, v in errors.items()] + [""]
    return "\n".join(out)


def plot(result: Dict[str, Any], out_dir: Path) -> List[str]:
    """Scaling plots (PNG): physics steps/s vs num_envs per line and the ratios to MuJoCo C;
    training steps/s vs num_envs when the training part has rows."""
    written = []
    rows = result.get("physics")
    if isinstance(rows, list) and rows:
        n = [r["num_envs"] for r in rows]
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.6))
        styles = {"bare_mjx": ("bare mjx.step (vmap)", "C0", "o-"), "env": ("env step (vmap)", "C1", "s-"),
                  "mujoco_c": (f"MuJoCo C rollout ({rows[0].get('mujoco_c_threads')} threads)", "C2", "^-"),
                  "mujoco_c_1thread": ("MuJoCo C, 1 thread, mj_step loop", "C3", "v--")}
        for key, (label, color, style) in styles.items():
            ax.plot(n, [r[f"{key}_physics_sps"] for r in rows], style, color=color, label=label)
        ax.set(xscale="log", yscale="log", xlabel="num_envs", ylabel="physics steps / s",
               title="Physics throughput")
        ax.set_xticks(n, [str(x) for x in n])
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="best")
        for key, (label, color, style) in list(styles.items())[:2]:
            ax2.plot(n, [r[f"{key}_over_mujoco_c"] for r in rows], style, color=color, label=f"{label} / C rollout")
            ax2.plot(n, [r[f"{key}_over_mujoco_c_1thread"] for r in rows], style.replace("-", ":"), color=color,
                     alpha=0.6, label=f"{label} / C 1 thread")
        ax2.axhline(1.0, color="k", lw=0.8)
        ax2.set(xscale="log", yscale="log", xlabel="num_envs", ylabel="ratio of physics steps/s",
                title="MJX relative to MuJoCo C")
        ax2.set_xticks(n, [str(x) for x in n])
        ax2.grid(True, which="both", alpha=0.3)
        ax2.legend(fontsize=8, loc="best")
        m = result["machine"]
        fig.suptitle(f"bipedjax physics, {m['cpu']} ({m['usable_cores']} cores), jax {result['versions'].get('jax')}",
                     fontsize=9)
        fig.tight_layout()
        path = out_dir / "physics_scaling.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(str(path))
    training = result.get("training")
    trows = training.get("rows") if isinstance(training, dict) else None
    if trows and all("num_envs" in r for r in trows):
        fig, ax = plt.subplots(figsize=(6.5, 4.6))
        labels = {"env_sps": "env alone, agent steps/s", "train_sps": "training, agent steps/s",
                  "updates_per_s": "training, gradient updates/s"}
        n = [r["num_envs"] for r in trows]
        for i, (k, label) in enumerate(labels.items()):
            if k in trows[0]:
                ax.plot(n, [r.get(k) for r in trows], "o-", color=f"C{i}", label=label)
        algo = f"{training['default_algo'].upper()} " if training.get("default_algo") else ""
        ax.set(xscale="log", yscale="log", xlabel="num_envs", ylabel="per second",
               title=f"{algo}training throughput (default config)")
        ax.set_xticks(n, [str(x) for x in n])
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = out_dir / "training_scaling.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(str(path))
    return written


# ---------------------------------------------------------------------------------------------
def main(argv: Optional[Sequence[str]] = None) -> Dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS), help="which parts to run (default all)")
    p.add_argument("--quick", action="store_true", help="everything small (<= 2 minutes)")
    p.add_argument("--num-envs", type=int, nargs="+", default=None,
                   help=f"physics batch sizes (default {' '.join(map(str, FULL_NUM_ENVS))}; quick "
                        f"{' '.join(map(str, QUICK_NUM_ENVS))})")
    p.add_argument("--steps-per-call", type=int, default=None,
                   help=f"agent steps per timed physics call (default 8, quick {QUICK_STEPS_PER_CALL})")
    p.add_argument("--repeats", type=int, default=None, help="timed rounds (default 5, quick 3)")
    p.add_argument("--json", default=None, help="write the JSON here (default: <out>/benchmark.json)")
    p.add_argument("--out", default=None, help="folder for the Markdown table and the PNG plots "
                                               "(default benchmarks/results/run; with --quick none unless given)")
    args = p.parse_args(argv)

    quick = args.quick
    num_envs = args.num_envs or (QUICK_NUM_ENVS if quick else FULL_NUM_ENVS)
    steps = args.steps_per_call or (QUICK_STEPS_PER_CALL if quick else 8)
    repeats = args.repeats or (3 if quick else 5)
    out_dir = Path(args.out) if args.out else (None if quick else RESULTS_DIR)
    json_path = args.json or (str(out_dir / "benchmark.json") if out_dir else None)

    t0 = time.perf_counter()
    env = bipedjax.BipedEnv(common.bench_config())
    result: Dict[str, Any] = {"machine": common.machine_info(), "versions": common.versions(), "quick": quick,
                              "parts": list(args.parts), "settings": env_sps.settings(env, steps, repeats)}
    result["settings"]["num_envs"] = list(num_envs)
    errors: Dict[str, str] = {}
    seconds: Dict[str, float] = {}

    def part(name: str, fn: Callable[[], Any], figures: Callable[[Any], Any] = lambda out: out):
        """Run one part: `result[name]` = figures(fn()) (its JSON data); returns fn()'s value,
        None when the part is not run or failed."""
        if name not in args.parts:
            return None
        start = time.perf_counter()
        out = None
        try:
            out = fn()
            result[name] = figures(out)
        except Exception as err:  # one broken part must not lose the others' figures
            errors[name] = f"{type(err).__name__}: {err}"
            common.log(traceback.format_exc())
        seconds[name] = time.perf_counter() - start
        return out

    memory: Optional[MemoryRun] = None
    if "memory" in args.parts and quick:
        # --quick: JAX's persistent compilation cache, in a temporary folder shared with the memory
        # part's train.py child, which runs the training part's program: started after the
        # training part, the child is to load that program instead of compiling it again (today it
        # compiles it: `short_training_args`; its figure, peak RSS, does not depend on the
        # overlap). The settings record the cache. (Loading a cached program, XLA logs a spurious
        # "+prefer-no-gather is not supported" machine mismatch: a tuning flag, not an
        # instruction set; it is the same machine.)
        cache = tempfile.TemporaryDirectory(prefix="bipedjax-quick-xla-cache-")
        jax.config.update("jax_compilation_cache_dir", cache.name)
        result["settings"]["jax_compilation_cache_dir"] = cache.name
        # the children's limits guard against a hang, not a slow machine: the quick run's brax SAC
        # child compiled past 300 s on this 2-core machine with a training run beside the tests
        memory = MemoryRun(quick, timeout_s=900, env={**os.environ, "JAX_COMPILATION_CACHE_DIR": cache.name})
    elif "memory" in args.parts:
        memory = MemoryRun(quick, timeout_s=900)
    # --quick: brax SAC and SB3 alongside the rest (their figures are smoke, not timings), and
    # our trainer's peer entry on the training part's program instead of a second compile of it.
    peers_child = PeersChild(timeout_s=900) if quick and "peers" in args.parts else None
    # The same for the env-only program of the training part: the physics part's (same batch and
    # number of steps in --quick; train_sps compiles its own when they differ).
    physics = part("physics", lambda: run_physics(env, num_envs, steps, repeats), lambda p: p.rows)
    env_program = physics.env_program if quick and physics is not None else None
    training = part("training", lambda: run_training(quick, env_program), lambda b: b.result)
    train_program = training.train_program if quick and training is not None else None
    if memory is not None and quick:
        memory.start()
    # The training part compiles the trainer's chunk once per num_envs: its compile seconds are
    # taken from there rather than compiled again. --quick also takes the env step's from the
    # physics part (a lax.scan of env steps compiles in about the time of one step).
    part("compile", lambda: quick_compile(result) if quick else run_compile(env, 1024, 3))
    if "compile" in result:
        result["compile"].update(training_compile(result))
    part("peers", lambda: run_peers(quick, train_program, peers_child))
    part("memory", lambda: (memory if memory.proc is not None or quick else memory.start()).result())
    if quick:
        result["note"] = ("--quick: a smoke run of every part at tiny sizes; its timings are not figures "
                          "(the brax SAC and SB3 peers run alongside the other parts; the training part times "
                          f"the physics part's env program, our trainer's peer entry ({peers.OURS}) trains on the "
                          "training part's program, and the memory part's train.py, started after the training "
                          "part, runs that program on one device)")
    result["errors"] = errors
    result["part_seconds"] = seconds
    result["total_seconds"] = time.perf_counter() - t0

    text = markdown(result)
    print(text)
    if json_path:
        common.write_json(json_path, result)
        common.log(f"[run] wrote {json_path}")
    if out_dir:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "benchmark.md").write_text(text + "\n")
        result["plots"] = plot(result, out_dir)
        if json_path:
            common.write_json(json_path, result)
        common.log(f"[run] wrote {out_dir / 'benchmark.md'} and {', '.join(result['plots'])}")
    return result


if __name__ == "__main__":
    main()
