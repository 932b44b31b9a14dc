"""The training loop's section of the config (`TrainConfig`), and the checks of how its devices
split the work (the layouts themselves are `bipedjax.training.devices`')."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Optional, Union

from bipedjax.config.checks import check, int_at_least, positive

MODES = ("data", "seeds", "pipeline")
"""The layouts of `train.parallel` (besides auto)."""


@dataclass(frozen=True)
class TrainConfig:
    """The training loop: parallel envs, step budget, replay, chunks, logs and checkpoints.

    Agent steps are counted summed over all envs (one iteration of the loop = num_envs agent
    steps); the budget is rounded up to whole chunks of chunk_iterations iterations.
    """

    num_envs: int = 64
    """Number of parallel envs (each iteration steps all of them once). With updates_per_step it
    sets how often each transition is replayed: 64 envs x 4 updates is one update per 16 new
    transitions."""
    total_steps: int = 2_000_000
    """Training budget in agent steps summed over all envs (rounded up to whole chunks)."""
    seed: int = 0
    """Random seed (seed k of --num-seeds K uses seed + k)."""
    num_seeds: int = 1
    """Independent agents trained at once, vmapped in one compiled program; each has its own logs
    and checkpoints in <ckpt_dir>/seed_<k>/ when more than one."""
    updates_per_step: int = 4
    """Gradient updates (critic, actor, targets) per iteration, i.e. per num_envs agent steps."""
    warmup_steps: int = 25_600
    """Agent steps (summed over envs) of uniform random actions, without updates, that fill the
    replay buffer before learning starts; also after a resume that did not restore the buffer."""
    lr_anneal_to: float = 0.1
    """Anneal both learning rates: from `lr_anneal_start` agent steps on they fall linearly to this
    fraction of `agent.actor_lr` and `agent.critic_lr` over `lr_anneal_steps` and stay there. 1.0:
    constant. Measured: annealed from 2.0M, twice the default budget keeps the walk on every seed
    (walking.md row 34); annealed within the 2.0M budget, no better (rows 36, 38). A resume may
    change the three (they plan the steps ahead)."""
    lr_anneal_start: int = 2_000_000
    """Agent steps (per seed) at which the annealing starts."""
    lr_anneal_steps: int = 1_000_000
    """Agent steps over which the learning rates fall to `lr_anneal_to` of their value."""
    replay_capacity: int = 1_000_000
    """Replay buffer size in transitions (per seed)."""
    chunk_iterations: int = 50
    """Iterations per jitted chunk (a lax.scan); logs and checkpoints happen between chunks."""
    log_interval: int = 100_000
    """Agent steps between log lines and metrics records (at the next chunk boundary)."""
    checkpoint_interval: int = 500_000
    """Agent steps between checkpoints (at the next chunk boundary); one is always written at the
    end. 0: only at the end."""
    max_to_keep: int = 3
    """Checkpoints kept per run (older ones are deleted); the best one is kept apart in best/."""
    eval_interval: int = 100_000
    """Agent steps between evaluations inside training (at the next chunk boundary, and one at the
    end): deterministic episodes scored by `bipedjax.evaluation.score`, logged as eval/*, and the
    best score's checkpoint kept in <run dir>/best/. 0: no evaluation."""
    eval_episodes: int = 20
    """Episodes per evaluation inside training (full length Tf, batched on MJX)."""
    ckpt_dir: str = "ckpt"
    """Run directory: checkpoints (<step>/ sub-dirs), metrics.jsonl and tb/ (TensorBoard)."""
    save_replay: bool = False
    """Also checkpoint the replay buffer (large: bytes per transition x capacity), for a
    bit-for-bit resume."""
    resume: Optional[str] = None
    """Resume from this run directory's latest checkpoint (its config must match this run's but
    for the fields a resume may change; train.py takes the saved config as the defaults)."""
    progress: bool = True
    """Show a tqdm progress bar."""
    tensorboard: bool = True
    """Write TensorBoard event files to <run dir>/tb/."""
    devices: Union[int, Literal["auto"]] = 1
    """Devices the run spreads over (`bipedjax.training.devices`): N, or auto (all this process
    sees; on a CPU host train.py first gives the process one XLA host device per physical core,
    on a GPU host all GPUs). How a process runs, not what it learns: a resume may change it.
    The library's default is 1; train.py's is auto."""
    parallel: Literal["auto", "data", "seeds", "pipeline"] = "auto"
    """How the devices share the work: data (the envs, their states and the replay split along
    the envs, each device sampling its share of every minibatch, the gradients averaged), seeds
    (the seeds split over the devices, no communication), pipeline (the actor's env chunk and the
    learner's chunk on 2 devices at once, each a chunk behind the other) or auto (seeds when
    num_seeds is a multiple of more than one device, else the pipeline on exactly 2 devices of
    one process, else data: what measured fastest, benchmarks/results/modes/)."""

    def validate(self) -> None:
        for name, low in (("num_envs", 1), ("total_steps", 1), ("num_seeds", 1), ("updates_per_step", 0),
                          ("warmup_steps", 0), ("replay_capacity", 1), ("chunk_iterations", 1),
                          ("log_interval", 1), ("checkpoint_interval", 0), ("max_to_keep", 1),
                          ("eval_interval", 0), ("eval_episodes", 1), ("lr_anneal_start", 0),
                          ("lr_anneal_steps", 1)):
            int_at_least(f"train.{name}", getattr(self, name), low)
        positive("train.lr_anneal_to", self.lr_anneal_to)
        check(self.lr_anneal_to <= 1.0, f"train.lr_anneal_to is a fraction of the learning rates, in (0, 1]; "
              f"got {self.lr_anneal_to!r}")
        check(isinstance(self.seed, int) and not isinstance(self.seed, bool) and 0 <= self.seed < 2**31,
              f"train.seed must be an integer in [0, 2^31), got {self.seed!r}")
        check(self.replay_capacity >= self.num_envs,
              f"train.replay_capacity ({self.replay_capacity}) must hold at least one step of all envs "
              f"(num_envs {self.num_envs})")
        check(isinstance(self.ckpt_dir, str) and self.ckpt_dir != "", "train.ckpt_dir must be a non-empty path")
        check_devices_spec(self.devices)
        resolve_mode(self.parallel, 1, self.num_seeds)  # a known layout name


def check_devices_spec(spec) -> None:
    """`train.devices` is a positive integer or "auto"."""
    check(spec == "auto" or (isinstance(spec, int) and not isinstance(spec, bool) and spec >= 1),
          f"train.devices must be a positive integer or auto, got {spec!r}")


def resolve_mode(parallel: str, count: int, num_seeds: int, processes: int = 1) -> str:
    """`train.parallel` for `count` devices: auto is what measured fastest on this project's 2-core
    CPU (benchmarks/results/modes/): seeds when the seeds fill the devices evenly (count > 1),
    else the pipeline on exactly 2 devices of one process, else data (a mesh of one device is the
    data layout: the one-device program)."""
    check(parallel in ("auto",) + MODES, f"train.parallel: unknown layout {parallel!r}; choose auto, "
                                          + ", ".join(MODES))
    if parallel != "auto":
        return parallel
    if count > 1 and num_seeds % count == 0:
        return "seeds"
    return "pipeline" if count == 2 and processes == 1 else "data"


def check_divisible(config, count: int, mode: Optional[str] = None) -> str:
    """Refuse (ConfigError, one line) what `count` devices cannot split; returns the mode."""
    t, agent = config.train, config.agent
    mode = resolve_mode(t.parallel, count, t.num_seeds) if mode is None else mode
    where = f"the {count} devices (train.devices {t.devices})"
    if mode == "data":
        check(t.num_envs % count == 0, f"train.num_envs ({t.num_envs}) must be a multiple of {where}")
        check(t.replay_capacity % count == 0,
              f"train.replay_capacity ({t.replay_capacity}) must be a multiple of {where}: each holds its share")
        per = 2 * count if agent.mirror_batches else count
        check(agent.batch_size % per == 0,
              f"agent.batch_size ({agent.batch_size}) must be a multiple of {per}: each of {where} samples its "
              f"share{', in mirrored halves' if agent.mirror_batches else ''}")
    elif mode == "seeds":
        check(t.num_seeds % count == 0, f"train.num_seeds ({t.num_seeds}) must be a multiple of {where} with "
                                        "train.parallel seeds")
    elif mode == "pipeline":
        check(count == 2, f"train.parallel pipeline runs the actor and the learner on 2 devices, got {count} "
                          f"(train.devices {t.devices})")
    return mode
