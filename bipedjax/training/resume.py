"""Resume: the one owner of continuing a run from its latest checkpoints.

`check(config)` refuses, before anything compiles, a resume whose checkpoints are missing,
unreadable, of another config format, at different steps for different seeds, or saved with a
config that differs from this run's but in `config.RESUME_MAY_DIFFER` (the host's settings, the
layout, what plans the steps ahead); it returns the checkpoints and their configs, read once.
`restore(config, fns, found)` then reads each seed's TrainState onto this run's layout (another
device count than the saving run's is fine: every array was saved as one global array), with
its replay buffer as `replay_rule` says, and stacks the seeds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, NamedTuple, Tuple

import jax

from bipedjax.agents.replay import can_relay
from bipedjax.config import RESUME_MAY_DIFFER, Config, ConfigError
from bipedjax.config.io import to_dict
from bipedjax.runs import checkpoint
from bipedjax.runs.checkpoint import CheckpointError, run_dirs
from bipedjax.training import devices
from bipedjax.training.program import (TrainFns, empty_replay, relay_replay, replay_shards, seed_template,
                                       stack_seeds)


class Found(NamedTuple):
    """The checkpoints a resume continues from, checked (`check`)."""

    dirs: List[Path]  # each seed's run directory
    step: int  # their common latest step
    layout: Dict[str, Any]  # how the saving run laid its state (`checkpoint.saved_layout`)
    replay_saved: bool  # every seed's checkpoint holds its replay buffer


def config_differences(saved: Config, new: Config) -> List[str]:
    """Dotted names of the fields that differ, the resumable fields (`RESUME_MAY_DIFFER`) excepted."""
    a, b = to_dict(saved), to_dict(new)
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


def check(config: Config) -> Found:
    """The checkpoints `config.train.resume` continues from (ConfigError or CheckpointError when
    they cannot be)."""
    resume_dir = Path(config.train.resume)
    dirs, steps = [], set()
    for d in run_dirs(resume_dir, config.train.num_seeds):
        d, step = checkpoint.resolve(d)
        differences = config_differences(checkpoint.load_config(d, step), config)
        if differences:
            raise ConfigError(f"cannot resume {d}: the config differs from the saved one in "
                              + "; ".join(differences[:5]) + (" ..." if len(differences) > 5 else ""))
        dirs.append(d)
        steps.add(step)
    if len(steps) > 1:
        raise CheckpointError(f"cannot resume {resume_dir}: the seeds' latest checkpoints differ ({sorted(steps)})")
    step = steps.pop()
    return Found(dirs=dirs, step=step, layout=checkpoint.saved_layout(dirs[0], step),
                 replay_saved=all(checkpoint.has_replay(d, step) for d in dirs))


def replay_rule(replay_saved: bool, saved_shards: int, shards: int, capacity: int, num_envs: int):
    """What a resume does with the saved replay buffers: ("keep" | "relay" | "refill", what the
    resume line adds).

    Kept as saved when the saving run split them into as many rings as this run does
    (`program.replay_shards`: one per device when data-parallel, else one); re-laid onto this
    run's rings when the capacity is a whole number of iterations (`replay.can_relay`:
    replay_capacity a multiple of num_envs, as the default 1,000,000 of 64); refilled with
    warm-up steps otherwise, and when none was saved."""
    if not replay_saved:
        return "refill", " (replay buffer not saved: refilling it with warm-up steps)"
    if saved_shards == shards:
        return "keep", ""
    if can_relay(capacity, num_envs):
        return "relay", f" (replay buffer re-laid from the saving run's {saved_shards} device shard(s) onto {shards})"
    return "refill", (f" (replay buffer saved in {saved_shards} device shard(s) cannot be re-laid onto {shards}: "
                      f"replay_capacity {capacity} is not a multiple of num_envs {num_envs}; refilling it with "
                      "warm-up steps)")


def restore(config: Config, fns: TrainFns, found: Found) -> Tuple[Any, List[Dict[str, Any]], str]:
    """(the seed-batched TrainState on the run's devices, each seed's host log state, what the
    resume line adds)."""
    t = config.train
    saved_shards = found.layout["replay_shards"]
    action, note = replay_rule(found.replay_saved, saved_shards, replay_shards(fns.layout), t.replay_capacity,
                               t.num_envs)
    template = seed_template(fns, config)
    no_replay = template.replace(replay=None)
    states, hosts = [], []
    for d in found.dirs:
        raw, host, replay = checkpoint.restore_state(d, found.step, template.replay if action != "refill" else None)
        try:
            state = checkpoint.as_structure(no_replay, raw)
        except (KeyError, IndexError, TypeError, ValueError) as err:
            raise CheckpointError(f"checkpoint {d / str(found.step)} does not fit this version's training state "
                                  f"({type(err).__name__}: {err})") from err
        state = jax.tree.map(_lay_out, state, no_replay)
        if action == "refill":
            replay = empty_replay(fns)
        elif action == "relay":
            replay = relay_replay(fns, replay, saved_shards)
        states.append(state.replace(replay=replay))
        hosts.append(host)
    return stack_seeds(fns, states), hosts, note


def _lay_out(x, template):
    """A restored array laid out as its template's sharding says (`devices.global_array`: every
    process holds it whole), or as it is where the template has none."""
    sharding = getattr(template, "sharding", None)
    if sharding is None or not isinstance(x, jax.Array):
        return x
    return devices.global_array(x, sharding)

