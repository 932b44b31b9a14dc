"""Orbax checkpoints of a training run, and `load_policy` (the only module importing orbax).

Layout of a run directory (`train.ckpt_dir`, default `ckpt/`; with --num-seeds K > 1, seed k's run
directory is `<ckpt_dir>/seed_<k>/`, each laid out as below and each loadable on its own):

  <run dir>/
    <step>/            one checkpoint; <step> = agent steps summed over all envs, e.g. 1024000/
      state/           orbax StandardSave of the TrainState without the replay buffer: actor,
                       critic, both targets, both Adam states, update counter, env states, OU
                       noise state, episode accumulators, iteration counter, RNG key
      config/          orbax JsonSave of `bipedjax.config.io.to_dict(config)`: the whole run's
                       config, with its format version
      host/            orbax JsonSave of the host-side log state (episode count, last 250 rewards)
      layout/          orbax JsonSave of the saving run's device layout: devices, train.parallel and
                       replay_shards, the rings each replay buffer was split into (one per device
                       when data-parallel)
      replay/          only with --save-replay: StandardSave of the replay buffer (data + ring
                       position and size); bytes per transition x capacity
    best/<step>/       the checkpoint of the best in-training evaluation so far (train.eval_interval;
                       `bipedjax.evaluation.score`), laid out as above without the replay
    metrics.jsonl, tb/ the run's log (`bipedjax.runs.log`)

A checkpoint is written at every `train.checkpoint_interval` agent steps and at the end; the last
`train.max_to_keep` are kept. Orbax writes each step into a temporary directory and renames it to
<step>/ only when complete, so a run killed mid-save leaves the previous checkpoint usable (the
unfinished `<step>.orbax-checkpoint-tmp-*` is ignored here). Saves are synchronous: the training
carry is donated to the next chunk, so it must not be read after that.

To read a checkpoint without bipedjax's trainer: `state` restores, without a target, as nested
dicts (["agent"] is the learner's `AgentState`); `config` is plain JSON. Zero-size arrays
(unused MJX fields) are not stored (orbax refuses them); `as_structure` recreates them.

`load_policy(run_dir, step=None) -> (policy, config)`: `policy(obs)` is the jitted deterministic
policy of the run's learner for one observation (29,) or a batch (N, 29), returning actions in
[-1, 1]; `config` is the `Config` rebuilt from the JSON. `step` is "best" (the best/ checkpoint),
"latest", a step number, or None: the best checkpoint when the run has one, else the latest;
`policy.which` says which. `load_learner_state(where, step, config) -> (learner, state)` is the
same read without the policy (the learner's whole saved state). A resume is
`bipedjax.training.resume`'s (it reads through `restore_items`).

A checkpoint saved by a version of another config format is refused in one line naming the
version and the commit to check out (`bipedjax.config.io.older_format_message`).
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

from bipedjax.agents.biped import biped_learner
from bipedjax.config import Config, ConfigError
from bipedjax.config.io import from_dict, to_dict
from bipedjax.runs import restore_errors
from bipedjax.runs.restore_errors import exit_process  # noqa: F401  (the command lines' exit)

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


def save_best(mgr: ocp.CheckpointManager, step: int, ts, config: Config, host: Dict[str, Any],
              layout: Optional[Dict[str, Any]] = None) -> None:
    """`save` into a best manager. A best at this step or later is from the trajectory a resume
    abandoned (the run was stopped after that evaluation, before its next checkpoint): the new best
    replaces it (orbax refuses a step it has, and max_to_keep=1 would keep the later one)."""
    for stale in [s for s in mgr.all_steps() if s >= step]:
        mgr.delete(stale)
    save(mgr, step, ts, config, host, False, layout)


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
    restore_errors.install()  # before: TensorStore's threads may print while the restore still fails
    try:
        with _reader(run_dir) as mgr:
            return mgr.restore(step, args=ocp.args.Composite(**items))
    except Exception as err:  # orbax/tensorstore raise many kinds; report them as one
        restore_errors.failed()
        gc.collect()  # the leftover read coroutines that are garbage already are finalized now
        detail = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        detail = detail.split(" See full TensorStore details")[0]
        raise CheckpointError(f"checkpoint {Path(run_dir) / str(step)} is corrupt or unreadable: "
                              f"{type(err).__name__}: {detail[:300]}") from err


def load_config(run_dir: Path, step: Optional[int] = None) -> Config:
    """The Config saved with a checkpoint (a parent of seed_<k>/ dirs reads seed_0's)."""
    run_dir = Path(run_dir)
    seeds = seed_dirs(run_dir)
    if seeds:
        run_dir = seeds[0]
    run_dir, step = resolve(run_dir, step)
    data = _restore(run_dir, step, config=ocp.args.JsonRestore()).config
    where = f"checkpoint {run_dir / str(step)}"
    try:
        return from_dict(data, what=where)
    except ConfigError as err:
        if "format" in str(err):
            raise CheckpointError(str(err)) from None
        raise CheckpointError(f"{where} has a config this version cannot read: {err}") from None
    except TypeError as err:
        raise CheckpointError(f"{where} has a config this version cannot read: {err}") from None


def saved_abstract(run_dir: Path, step: int, item: str):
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


def saved_layout(run_dir: Path, step: int) -> Dict[str, Any]:
    """How the run that wrote checkpoint `step` laid its state on devices (`LAYOUT`)."""
    if not (Path(run_dir) / str(step) / LAYOUT).is_dir():
        return {"devices": 1, "parallel": "data", "replay_shards": 1}
    return dict(_restore(run_dir, step, **{LAYOUT: ocp.args.JsonRestore()})[LAYOUT])


def has_replay(run_dir: Path, step: int) -> bool:
    return (Path(run_dir) / str(step) / "replay").is_dir()


def restore_state(run_dir: Path, step: int, replay_template=None) -> Tuple[Any, Dict[str, Any], Any]:
    """(the saved TrainState as nested dicts, onto this process's first device; the host log
    state; the replay buffer restored onto `replay_template`'s shardings, or None without a
    template). The state is read as it was saved, without a target: orbax refuses another
    device count's arrays with one, and `as_structure` fits it to this version's structure."""
    items = {"state": ocp.args.StandardRestore(saved_abstract(run_dir, step, "state")), "host": ocp.args.JsonRestore()}
    if replay_template is not None:
        default = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
        items["replay"] = ocp.args.StandardRestore(jax.tree.map(
            lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=getattr(x, "sharding", None) or default),
            replay_template))
    restored = _restore(run_dir, step, **items)
    return restored.state, dict(restored.host or {}), (restored.replay if replay_template is not None else None)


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
    state read into the learner's own state structure (`biped_learner(config).init`'s), onto this
    process's first device whatever devices the saving run used. The learner acts and reads its
    critics; to update as the run did, build `bipedjax.training.program.training_learner(config)`
    (it carries the run's agent-step clock and schedule)."""
    state = _restore(where, step, state=ocp.args.StandardRestore(saved_abstract(where, step, "state"))).state
    learner = biped_learner(config)
    try:
        agent = as_structure(jax.eval_shape(learner.init, jax.random.PRNGKey(0)), state["agent"])
    except (KeyError, IndexError, TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {where / str(step)} is from an incompatible model: its saved state holds "
                              f"no {config.agent.algo} learner that fits its config ({type(err).__name__}: {err})"
                              ) from err
    return learner, agent


def as_structure(template, raw):
    """The arrays of an orbax restore without a target (`raw`: dicts for structs, named tuples and
    dicts, lists for tuples) in the pytree structure of `template` (ShapeDtypeStructs), each
    checked for its shape; the zero-size leaves `save` leaves out are zeros again. A checkpoint
    saved with a reward term since removed keeps it in its env metrics; only the template's are read."""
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
