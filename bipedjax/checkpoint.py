"""Orbax checkpoints of a training run, resume, and `load_policy` (the only module importing orbax).

Layout of a run directory (`train.ckpt_dir`, default `ckpt/`; with --num-seeds K > 1, seed k's run
directory is `<ckpt_dir>/seed_<k>/`, each laid out as below and each loadable on its own):

  <run dir>/
    <step>/            one checkpoint; <step> = agent steps summed over all envs, e.g. 1024000/
      state/           orbax StandardSave of the TrainState without the replay buffer: actor,
                       critic, both targets, both Adam states, update counter, env states, OU
                       noise state, episode accumulators, iteration counter, RNG key
      config/          orbax JsonSave of `bipedjax.config.to_dict(config)`: the whole run's config
      host/            orbax JsonSave of the host-side log state (episode count, last 250 rewards)
      layout/          orbax JsonSave of the saving run's device layout: devices, train.parallel and
                       replay_shards, the rings each replay buffer was split into (one per device
                       when data-parallel; a checkpoint without it ran on one device)
      replay/          only with --save-replay: StandardSave of the replay buffer (data + ring
                       position and size); bytes per transition x capacity
    best/<step>/       the checkpoint of the best in-training evaluation so far (train.eval_interval;
                       bipedjax/eval_training.py's score), laid out as above without the replay
    metrics.jsonl, tb/ the run's log (see bipedjax/runlog.py)

A checkpoint is written at every `train.checkpoint_interval` agent steps and at the end; the last
`train.max_to_keep` are kept. Orbax writes each step into a temporary directory and renames it to
<step>/ only when complete, so a run killed mid-save leaves the previous checkpoint usable (the
unfinished `<step>.orbax-checkpoint-tmp-*` is ignored here). Saves are synchronous: the training
carry is donated to the next chunk, so it must not be read after that.

To read a checkpoint without bipedjax's trainer: `state` restores, without a target, as nested
dicts (["agent"] is the learner's state, whose fields its learner module documents); `config` is
plain JSON. Zero-size arrays (unused MJX fields) are not stored (orbax refuses them);
`restore_run` recreates them from the template.

`load_policy(run_dir, step=None) -> (policy, config)`: `policy(obs)` is the jitted deterministic
policy of the run's learner (`bipedjax.program.biped_learner`) for one observation (29,) or a
batch (N, 29), returning actions in [-1, 1]; `config` is the
`Config` rebuilt from the JSON. `step` is "best" (the best/ checkpoint), "latest", a step number,
or None: the best checkpoint when the run has one, else the latest; `policy.which` says which.
`load_learner_state(where, step, config) -> (learner, state)` is the same read without the policy
(the learner's whole saved state: both critics, targets, optimizers), and
`load_replay_rows(where, step)` the filled rows of a saved replay buffer (`bipedjax.td_errors`).
A resume always continues from the latest. Resume without a saved replay buffer starts from an empty buffer,
which the trainer refills with `train.warmup_steps` of random actions before learning resumes.
Every array is saved as one global array, whatever the devices it was split over, so a resume
may run on another device count: `restore_run` restores onto the new run's shardings (the
abstract arrays of `bipedjax.program.seed_template`); the replay buffer's rings are then re-laid
or refilled by the trainer's rule (`bipedjax.trainer`).
"""

from __future__ import annotations

import dataclasses
import gc
import logging
import os
import sys
import traceback
from pathlib import Path
from typing import Any, Callable, Dict, List, NamedTuple, NoReturn, Optional, Tuple, Union

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

from bipedjax import devices
from bipedjax.config import DEFAULT_MODEL_PATH, RESUME_MAY_DIFFER, Config, ConfigError
from bipedjax.config_io import from_dict, replace_path, to_dict
from bipedjax.env import BipedEnv
from bipedjax.program import biped_learner
from bipedjax.replay import Transition
from bipedjax.rewards import unaliased

logging.getLogger("absl").setLevel(logging.ERROR)  # orbax's absl warnings about read-only dirs etc.

BEST = "best"
"""The sub-directory of a run that holds its best checkpoint."""
LAYOUT = "layout"
"""The checkpoint item that says how the saving run laid its state on devices: {"devices": D,
"parallel": mode, "replay_shards": rings per seed's replay buffer}."""


class CheckpointError(ValueError):
    """A checkpoint directory is missing, empty, unreadable or does not fit the run."""


# run directories ----------------------------------------------------------------------------
SEED_PREFIX = "seed_"


def run_dirs(root, num_seeds: int) -> List[Path]:
    """Where each seed of a run logs and checkpoints: `root` itself for one seed, else
    `root/seed_<k>` (each loadable on its own)."""
    root = Path(root)
    return [root] if num_seeds == 1 else [root / f"{SEED_PREFIX}{k}" for k in range(num_seeds)]


def seed_dirs(root) -> List[Path]:
    """The per-seed run directories of a --num-seeds K > 1 run, by seed (empty when `root` is a
    run directory itself, or holds no seed_<k>/)."""
    root = Path(root)
    if not root.is_dir() or _steps(root):
        return []
    found = [p for p in root.glob(f"{SEED_PREFIX}*") if p.is_dir() and p.name[len(SEED_PREFIX):].isdigit()]
    return sorted(found, key=lambda p: int(p.name[len(SEED_PREFIX):]))


# writing ----------------------------------------------------------------------------------
def manager(run_dir: Path, max_to_keep: int) -> ocp.CheckpointManager:
    """A CheckpointManager for writing a run's checkpoints into run_dir."""
    run_dir = Path(run_dir).absolute()
    run_dir.mkdir(parents=True, exist_ok=True)
    options = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, create=True, enable_async_checkpointing=False)
    return ocp.CheckpointManager(run_dir, options=options)


def best_manager(run_dir: Path) -> ocp.CheckpointManager:
    """A CheckpointManager for <run_dir>/best/, which keeps only the best evaluation's checkpoint."""
    return manager(Path(run_dir) / BEST, 1)


def _drop_empty(tree):
    return jax.tree.map(lambda x: None if np.size(x) == 0 else x, tree)


def save(mgr: ocp.CheckpointManager, step: int, ts, config: Config, host: Dict[str, Any], save_replay: bool,
         layout: Optional[Dict[str, Any]] = None) -> None:
    """Write one seed's TrainState `ts` (no seed axis) as checkpoint `step`, with the run's device
    `layout` (`LAYOUT`). Every process of a distributed run calls it (orbax's multi-host save:
    each writes its own shards)."""
    items = {
        "state": ocp.args.StandardSave(_drop_empty(ts.replace(replay=None))),
        "config": ocp.args.JsonSave(to_dict(config)),
        "host": ocp.args.JsonSave(host),
    }
    if layout is not None:
        items[LAYOUT] = ocp.args.JsonSave(layout)
    if save_replay:
        items["replay"] = ocp.args.StandardSave(ts.replay)
    mgr.save(step, args=ocp.args.Composite(**items), force=True)
    mgr.wait_until_finished()


# reading ----------------------------------------------------------------------------------
def _steps(run_dir: Path) -> List[int]:
    return sorted(int(p.name) for p in run_dir.iterdir() if p.is_dir() and p.name.isdigit())


def latest_step(run_dir: Path) -> Optional[int]:
    """The step of a run directory's latest finished checkpoint (None: none yet)."""
    run_dir = Path(run_dir)
    steps = _steps(run_dir) if run_dir.is_dir() else []
    return steps[-1] if steps else None


def replay_steps(run_dir: Path) -> List[int]:
    """The steps of a run directory's checkpoints that kept their replay buffer (--save-replay)."""
    run_dir = Path(run_dir)
    return [s for s in (_steps(run_dir) if run_dir.is_dir() else []) if (run_dir / str(s) / "replay").is_dir()]


def best_step(run_dir: Path) -> Optional[int]:
    """The step of a run's best checkpoint (<run>/best/; None: the run has none)."""
    return latest_step(Path(run_dir) / BEST)


def commit_stamp(run_dir: Path, step: int) -> Optional[int]:
    """When checkpoint `step` of `run_dir` (a run dir or its best/) was committed, in ns since the
    epoch (orbax's step metadata; None where it has none): with the step, it tells a checkpoint
    from another of the same step written by a later run in the same directory, and it survives
    a copy of the run (a file's mtime does not)."""
    from etils import epath

    return ocp.path.step.Metadata(int(step), epath.Path(Path(run_dir).absolute() / str(int(step)))).commit_timestamp_nsecs


def resolve(run_dir: Path, step: Optional[int] = None) -> Tuple[Path, int]:
    """(the run dir, the step to read), or a CheckpointError naming the directory and the problem."""
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise CheckpointError(f"checkpoint directory {run_dir} does not exist")
    if not run_dir.is_dir():
        raise CheckpointError(f"checkpoint directory {run_dir} is not a directory")
    steps = _steps(run_dir)
    if not steps:
        seeds = [p.name for p in seed_dirs(run_dir)]
        if seeds:
            raise CheckpointError(f"checkpoint directory {run_dir} holds one run per seed ({', '.join(seeds)}): "
                                  f"pass one of them, e.g. {run_dir / seeds[0]}")
        unfinished = sorted(p.name for p in run_dir.glob("*.orbax-checkpoint-tmp*"))
        what = f"only an unfinished save ({unfinished[0]})" if unfinished else "no <step>/ sub-directories"
        raise CheckpointError(f"checkpoint directory {run_dir} holds no finished checkpoint ({what})")
    if step is None:
        step = steps[-1]
    elif step not in steps:
        raise CheckpointError(f"checkpoint directory {run_dir} has no step {step} (steps: {', '.join(map(str, steps))})")
    missing = [item for item in ("state", "config") if not (run_dir / str(step) / item).is_dir()]
    if missing:
        raise CheckpointError(f"checkpoint {run_dir / str(step)} is corrupt or incomplete: missing {', '.join(missing)}/")
    return run_dir, step


def _reader(run_dir: Path) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(create=False, read_only=True)
    return ocp.CheckpointManager(Path(run_dir).absolute(), options=options)


def _restore(run_dir: Path, step: int, **items) -> Any:
    global _RESTORE_FAILED
    _drop_orbax_leftovers()  # before: TensorStore's threads may print while the restore still fails
    try:
        with _reader(run_dir) as mgr:
            return mgr.restore(step, args=ocp.args.Composite(**items))
    except Exception as err:  # orbax/tensorstore raise many kinds; report them as one
        _RESTORE_FAILED = True
        gc.collect()  # the leftover read coroutines that are garbage already are finalized now
        detail = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        detail = detail.split(" See full TensorStore details")[0]
        raise CheckpointError(f"checkpoint {Path(run_dir) / str(step)} is corrupt or unreadable: "
                              f"{type(err).__name__}: {detail[:300]}") from err


def _from_orbax(unraisable) -> bool:
    """Whether an unraisable exception comes from orbax's own code (a read coroutine of a failed
    restore)."""
    code = getattr(unraisable.object, "cr_code", None)
    if code is not None and "orbax" in code.co_filename:
        return True
    return any("orbax" in f.f_code.co_filename for f, _ in traceback.walk_tb(unraisable.exc_traceback))


def _closed_loop_callback(exc_type, exc, tb) -> bool:
    """Whether an exception is asyncio refusing a callback for a loop already closed (TensorStore's
    threads finishing reads for orbax's loop after a failed restore)."""
    frames = [f.f_code.co_filename for f, _ in traceback.walk_tb(tb)]
    return (exc_type is RuntimeError and str(exc) == "Event loop is closed" and bool(frames)
            and all(name.endswith(("asyncio/base_events.py", "asyncio\\base_events.py")) for name in frames))


_RESTORE_FAILED = False
"""Whether a restore failed in this process (`exit_process`)."""


def _drop_orbax_leftovers() -> None:
    """Keep a failed restore to its one CheckpointError (installed before the first restore).

    When one array of a checkpoint cannot be read, orbax stops its restore and closes its event
    loop, but its reads of the other arrays go on: TensorStore's threads then hand their results
    to the closed loop ("RuntimeError: Event loop is closed", printed through sys.excepthook or,
    from TensorStore's own threads, sys.unraisablehook with no object), and the read coroutines
    raise again when Python finalizes them ("Exception ignored in: <coroutine ...
    _read_array_index_and_device_put>" with TensorStore's whole spec): about 100 lines, before and
    after the one-line error, for a checkpoint with one truncated file, some of the time. Exactly
    these are dropped; every other exception still reaches the previous hooks."""
    if getattr(sys.unraisablehook, "drops_orbax_leftovers", False):
        return
    previous_unraisable, previous_except = sys.unraisablehook, sys.excepthook

    def unraisable_hook(unraisable):
        closed_loop = _closed_loop_callback(unraisable.exc_type, unraisable.exc_value, unraisable.exc_traceback)
        if not (closed_loop or _from_orbax(unraisable)):
            previous_unraisable(unraisable)

    def except_hook(exc_type, exc, tb):
        if not _closed_loop_callback(exc_type, exc, tb):
            previous_except(exc_type, exc, tb)

    unraisable_hook.drops_orbax_leftovers = True
    sys.unraisablehook, sys.excepthook = unraisable_hook, except_hook


def exit_process(code: int) -> NoReturn:
    """End a command line with `code`. After a failed restore, without finalizing the interpreter:
    TensorStore's threads may still be finishing orbax's reads, and at finalization the hooks above
    are gone, so their leftovers would print after the one-line error."""
    if _RESTORE_FAILED:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


def load_config(run_dir: Path, step: Optional[int] = None) -> Config:
    """The Config saved with a checkpoint (a parent of seed_<k>/ dirs reads seed_0's)."""
    run_dir = Path(run_dir)
    seeds = seed_dirs(run_dir)
    if seeds:
        run_dir = seeds[0]
    run_dir, step = resolve(run_dir, step)
    data = _restore(run_dir, step, config=ocp.args.JsonRestore()).config
    try:
        return from_dict(data)
    except (ConfigError, TypeError) as err:
        raise CheckpointError(f"checkpoint {run_dir / str(step)} has a config this version cannot read: {err}") from err


def config_differences(saved: Config, new: Config) -> List[str]:
    """Dotted names of the fields that differ, the resumable fields (`config.RESUME_MAY_DIFFER`)
    excepted. Rewards are compared as `rewards.unaliased` spells them: a run of r1
    with the capped speed term in its extra_scales resumes as `r1-capped`."""
    a, b = (to_dict(dataclasses.replace(c, reward=unaliased(c.reward))) for c in (saved, new))
    for d in (a, b):
        for path in RESUME_MAY_DIFFER:
            section, name = path.split(".")
            d[section].pop(name, None)

    def diff(x, y, prefix):
        if isinstance(x, dict) and isinstance(y, dict):
            out = []
            for key in sorted(set(x) | set(y)):
                out += diff(x.get(key), y.get(key), f"{prefix}{key}.")
            return out
        return [] if _same(x, y) else [f"{prefix[:-1]} (saved {x!r}, now {y!r})"]

    return diff(a, b, "")


def _same(x, y) -> bool:
    if isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
        return len(x) == len(y) and all(_same(u, v) for u, v in zip(x, y))
    return x == y


def check_resume(config: Config, resume_dir: Path) -> List[Tuple[Path, int]]:
    """Refuse a resume whose checkpoint is unusable or whose config differs; returns (dir, step)s."""
    found = []
    for d in run_dirs(resume_dir, config.train.num_seeds):
        d, step = resolve(d)
        saved = load_config(d, step)
        differences = config_differences(saved, config)
        if differences:
            raise ConfigError(f"cannot resume {d}: the config differs from the saved one in "
                              + "; ".join(differences[:5]) + (" ..." if len(differences) > 5 else ""))
        found.append((d, step))
    steps = {step for _, step in found}
    if len(steps) > 1:
        raise CheckpointError(f"cannot resume {resume_dir}: the seeds' latest checkpoints differ ({sorted(steps)})")
    return found


def _abstract(tree):
    """ShapeDtypeStructs to restore onto: each keeps its own sharding (the run's layout,
    `bipedjax.program.seed_template`), else device 0."""
    default = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=getattr(x, "sharding", None) or default),
                        tree)


def _saved_abstract(run_dir: Path, step: int, item: str):
    """ShapeDtypeStructs of a checkpoint's item as it was saved, each on this process's first
    device (what a restore without the saving run's devices can read)."""
    device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    try:
        with ocp.StandardCheckpointer() as reader:
            saved = reader.metadata((Path(run_dir) / str(step) / item).absolute()).item_metadata
    except Exception as err:  # orbax raises many kinds for a missing or broken metadata file
        raise CheckpointError(f"checkpoint {Path(run_dir) / str(step)} is corrupt or unreadable: its {item} "
                              f"metadata ({type(err).__name__}: {str(err).strip()[:200]})") from err
    if saved is None:
        raise CheckpointError(f"checkpoint {Path(run_dir) / str(step)} is corrupt or unreadable: no {item} metadata")
    return jax.tree.map(lambda m: jax.ShapeDtypeStruct(m.shape, m.dtype, sharding=device), saved)


def _lay_out(x, template):
    """A restored array laid out as its template's sharding says (`devices.global_array`: every
    process holds it whole), or as it is where the template has none."""
    sharding = getattr(template, "sharding", None)
    if sharding is None or not isinstance(x, jax.Array):
        return x
    return devices.global_array(x, sharding)


def saved_layout(run_dir: Path, step: int) -> Dict[str, Any]:
    """How the run that wrote checkpoint `step` laid its state on devices (`LAYOUT`); a
    checkpoint from before layouts were saved ran on one device."""
    if not (Path(run_dir) / str(step) / LAYOUT).is_dir():
        return {"devices": 1, "parallel": "data", "replay_shards": 1}
    return dict(_restore(run_dir, step, **{LAYOUT: ocp.args.JsonRestore()})[LAYOUT])


class Restored(NamedTuple):
    """What `restore_run` read."""

    states: List[Any]  # each seed's TrainState; replay None where none is restored
    step: int
    hosts: List[Dict[str, Any]]  # each seed's host log state
    replay_saved: bool  # every seed's checkpoint holds its replay buffer
    layout: Dict[str, Any]  # the saving run's layout (`saved_layout`)


def restore_run(config: Config, resume_dir: Path, state_template,
                load_replay: Callable[[Dict[str, Any]], bool] = lambda layout: True) -> Restored:
    """Each seed's TrainState, their step and host log states, from resume_dir.

    `state_template` is one seed's TrainState as ShapeDtypeStructs, with the shardings to
    restore onto (another device count than the saving run's is fine: every array is global);
    the replay buffer is restored where it was saved and `load_replay(saved layout)` wants it.
    """
    found = check_resume(config, resume_dir)
    no_replay = state_template.replace(replay=None)
    layout = saved_layout(*found[0])
    replay_saved = all((d / str(step) / "replay").is_dir() for d, step in found)
    with_replay = replay_saved and load_replay(layout)
    states, hosts = [], []
    for d, step in found:
        # The state is read onto this process's first device in the structure it was saved in, then
        # fitted onto this version's structure and laid out as the template: a checkpoint from
        # before a field existed that is None when off (agent.policy_average's averaged actor,
        # agent.normalize_observations' statistics) has no such key, which a target would refuse,
        # and orbax refuses to read another device count's arrays without a target.
        items = {"state": ocp.args.StandardRestore(_saved_abstract(d, step, "state")), "host": ocp.args.JsonRestore()}
        if with_replay:
            items["replay"] = ocp.args.StandardRestore(_abstract(state_template.replay))
        restored = _restore(d, step, **items)
        try:
            state = _as_structure(no_replay, restored.state)
        except (KeyError, IndexError, TypeError, ValueError) as err:
            raise CheckpointError(f"checkpoint {d / str(step)} does not fit this version's training state "
                                  f"({type(err).__name__}: {err})") from err
        state = jax.tree.map(_lay_out, state, no_replay)
        states.append(state.replace(replay=restored.replay if with_replay else None))
        hosts.append(dict(restored.host or {}))
    return Restored(states=states, step=found[0][1], hosts=hosts, replay_saved=replay_saved, layout=layout)


# the policy -------------------------------------------------------------------------------
def select(run_dir: Path, step: Union[int, str, None] = None) -> Tuple[Path, int, str]:
    """(the directory holding the checkpoint, its step, which: "best" | "latest" | "step") for a
    run directory and a step choice (see the module docstring)."""
    run_dir = Path(run_dir)
    best_dir = run_dir / BEST
    has_best = best_dir.is_dir() and bool(_steps(best_dir))
    if step == "best" or (step is None and has_best):
        if not has_best:
            raise CheckpointError(f"checkpoint directory {run_dir} has no best checkpoint ({BEST}/ is missing or "
                                  "empty: the run did not evaluate; train with --eval-interval)")
        return (*resolve(best_dir), "best")
    if step in (None, "latest"):
        return (*resolve(run_dir), "latest")
    if isinstance(step, str):
        if not step.isdigit():
            raise CheckpointError(f"unknown checkpoint step {step!r}: use best, latest or a step number")
        step = int(step)
    if has_best and step in _steps(best_dir) and run_dir.is_dir() and step not in _steps(run_dir):
        return (*resolve(best_dir, step), "best")
    return (*resolve(run_dir, step), "step")


@dataclasses.dataclass(frozen=True)
class Policy:
    """The deterministic actor of a checkpoint: `policy(obs)` for obs (29,) or (N, 29)."""

    params: Any
    apply: Callable
    step: int
    run_dir: Path  # the run (its metrics.jsonl); the checkpoint itself may be in run_dir/best/
    which: str = "step"  # "best", "latest" or "step": how `step` was chosen
    committed_ns: Optional[int] = None  # the checkpoint's `commit_stamp`

    def __call__(self, obs) -> jax.Array:
        return self.apply(self.params, jnp.asarray(obs, jnp.float32))


def load_policy(ckpt_dir, step: Union[int, str, None] = None) -> Tuple[Policy, Config]:
    """(policy, config) from a run directory's checkpoint: the best one if the run has one, else
    the latest; or `step` ("best", "latest" or a step number).

    The policy is whatever the run's learner says it is: the saved learner state is read into
    the learner's own state structure (`biped_learner(config).init`'s), and the policy is its
    `policy` on its `policy_params`; nothing here names a learner's parameters.

    Raises CheckpointError (a ValueError) naming the directory when it is missing, empty, holds
    per-seed runs (pass `<dir>/seed_<k>`), or is corrupt.
    """
    run_dir = Path(ckpt_dir)
    where, step, which = select(run_dir, step)
    config = load_config(where, step)
    learner, agent = load_learner_state(where, step, config)
    params = learner.policy_params(agent)
    return Policy(params=params, apply=jax.jit(learner.policy), step=step, run_dir=run_dir, which=which,
                  committed_ns=commit_stamp(where, step)), config


def load_learner_state(where: Path, step: int, config: Config) -> Tuple[Any, Any]:
    """(learner, its saved state) of checkpoint `step` in run directory `where`: the saved learner
    state read into the learner's own state structure (`bipedjax.program.biped_learner(config)
    .init`'s; the learner has the mirror maps, so it can update as the run did), onto this
    process's first device whatever devices the saving run used."""
    state = _restore(where, step, state=ocp.args.StandardRestore(_saved_abstract(where, step, "state"))).state
    learner = biped_learner(config)  # the run's own learner, mirror maps included (its actor update needs them)
    try:
        agent = _as_structure(jax.eval_shape(learner.init, jax.random.PRNGKey(0)), state["agent"])
    except (KeyError, IndexError, TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {where / str(step)} is from an incompatible model: its saved state holds "
                              f"no {config.agent.algo} learner that fits its config ({type(err).__name__}: {err})"
                              ) from err
    return learner, agent


def load_replay_rows(where: Path, step: int) -> Transition:
    """The filled rows of checkpoint `step`'s replay buffer as numpy (every ring of a
    data-parallel run's buffer, `bipedjax.replay.relay_shards`' layout)."""
    if not (Path(where) / str(step) / "replay").is_dir():
        raise CheckpointError(f"checkpoint {Path(where) / str(step)} holds no replay buffer "
                              f"(train with --save-replay, as the experiment runner does)")
    raw = _restore(where, step, replay=ocp.args.StandardRestore(_saved_abstract(where, step, "replay"))).replay
    data = {k: np.asarray(v) for k, v in raw["data"].items() if v is not None}
    shards = int(saved_layout(where, step).get("replay_shards", 1))
    capacity = data["reward"].shape[0]
    size = int(np.asarray(raw["size"]).reshape(-1)[0])  # rows filled in each ring
    rows = np.concatenate([np.arange(size) + d * (capacity // shards) for d in range(shards)])
    return Transition(**{k: v[rows] for k, v in data.items()})


def _as_structure(template, raw):
    """The arrays of an orbax restore without a target (`raw`: dicts for structs, named tuples and
    dicts, lists for tuples) in the pytree structure of `template` (ShapeDtypeStructs), each
    checked for its shape; the zero-size leaves `save` leaves out are zeros again."""
    def at(path):
        node = raw
        for key in path:
            if isinstance(key, jax.tree_util.GetAttrKey):
                node = node[key.name]
            elif isinstance(key, jax.tree_util.DictKey):
                node = node[key.key]
            elif isinstance(key, jax.tree_util.SequenceKey):
                node = node[key.idx]
            else:
                raise TypeError(f"cannot follow {key!r}")
        return node

    def per_step_metric(path):
        # the env state's metrics (reward/<term>) are each step's values, written anew by every
        # step: a term added since the checkpoint was saved starts from zeros, as at a reset
        names = [getattr(key, "name", getattr(key, "key", None)) for key in path]
        return names[:2] == ["env_state", "metrics"] and len(names) == 3

    paths, treedef = jax.tree_util.tree_flatten_with_path(template)
    leaves = []
    for path, expected in paths:
        if np.prod(expected.shape) == 0:  # not stored (`save`)
            leaves.append(jnp.zeros(expected.shape, expected.dtype))
            continue
        try:
            value = jnp.asarray(at(path))
        except KeyError:
            if not per_step_metric(path):
                raise
            value = jnp.zeros(expected.shape, expected.dtype)
        if value.shape != expected.shape:
            raise ValueError(f"{jax.tree_util.keystr(path)} has shape {value.shape}, the config's learner "
                             f"{expected.shape}")
        leaves.append(value.astype(expected.dtype))
    return jax.tree_util.tree_unflatten(treedef, leaves)


# compatibility ------------------------------------------------------------------------------
def resolve_model_path(config: Config, where: Path) -> Config:
    """The run's model file; a run copied from elsewhere falls back to this checkout's model."""
    path = Path(config.env.model_path)
    if path.is_file():
        return config
    if path.name == Path(DEFAULT_MODEL_PATH).name and Path(DEFAULT_MODEL_PATH).is_file():
        print(f"note: the run's model {path} does not exist here; using {DEFAULT_MODEL_PATH}")
        return replace_path(config, "env.model_path", DEFAULT_MODEL_PATH)
    raise CheckpointError(f"checkpoint {where}: its model file {path} does not exist "
                          "(pass --override env.model_path=PATH)")


def policy_env(policy: Policy, config: Config, where: Path) -> BipedEnv:
    """The evaluation env of `config` (no auto-reset), after checking that the checkpoint's
    policy acts on its observations with actions it takes (CheckpointError otherwise)."""
    try:
        env = BipedEnv(config, auto_reset=False)
    except ConfigError:
        raise
    except ValueError as err:
        raise CheckpointError(f"checkpoint {where} is from an incompatible model: {_first_line(err)}") from None
    try:
        action = np.asarray(policy(np.zeros((2, env.observation_size), np.float32)))
    except Exception as err:  # noqa: BLE001 - flax shape errors and the like
        raise CheckpointError(f"checkpoint {where} is from an incompatible model: its actor cannot act on the env's "
                              f"{env.observation_size} observations with the saved network "
                              f"({type(err).__name__}: {_first_line(err)[:200]})") from None
    if action.shape != (2, env.action_size):
        raise CheckpointError(f"checkpoint {where} is from an incompatible model: its actor gives actions of shape "
                              f"{action.shape[1:]}, the env takes ({env.action_size},)")
    return env


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0][:300] if text else type(err).__name__
