"""Devices, the mesh and hosts: how one training program spreads over one CPU core or many
GPUs and processes.

The training program (`bipedjax.training.program`) is one `jax.shard_map` over a 1-D `Mesh` of the run's
devices, axis `AXIS`, in one of three layouts (`train.parallel`):

  data      data-parallel: the envs, their env and exploration-noise states and the replay
            buffer are split along the env axis (device d holds envs [d n/D, (d+1) n/D) and the
            replay of their transitions, a ring of replay_capacity / D rows); each device
            samples its share batch_size / D of every minibatch from its own replay shard, and
            the learner's optimizers average the gradients over the mesh (`lax.pmean`,
            `bipedjax.agents.optimizers.average_gradients`), so the parameters and optimizer states are
            replicated and stay identical. A mesh of one device is this same program and
            computes the single-device run bit for bit.
  seeds     seeds on the mesh: the seed axis is split over the devices (num_seeds a multiple of
            them), each device runs its seeds' whole training, with no collective at all.
  pipeline  actor and learner on two devices (`bipedjax.training.pipeline`): see there.

`Layout` is the resolved choice (mode, devices, mesh); `layout(config)` resolves
`train.devices` (N or auto) and `train.parallel` against the devices this process sees and
refuses, in one line (`ConfigError`), counts that do not divide (`bipedjax.config.train.
check_divisible`, which `Config.validate` calls when `train.devices` is a number).

A CPU host shows one XLA device unless `--xla_force_host_platform_device_count=N` is set before
jax starts its backend: `set_host_devices(N)` does that (train.py and experiment.py call it
from `--devices` before anything touches jax; auto gives one per physical core,
`physical_cores()`). On a GPU host the flag does nothing to the GPUs, and `--devices N` takes
the first N of them.

Multi-host (`train.py --distributed`): `distributed_init` calls `jax.distributed.initialize`
(CPU collectives through gloo); the mesh then spans every process's devices (`train.devices`
auto or their total). Every process runs the same program on global arrays, and the compiled
init and chunk compute only the shards of this process's devices (their envs, states and replay
rows never exist elsewhere); `to_host` / `local_copy` bring global arrays to the host for logs
and evaluation; `is_primary` (process 0) writes the logs, evaluations and TensorBoard, and
`agree` makes the host decisions every process must share (saving a best checkpoint) process 0's.
"""

from __future__ import annotations

import os
import re
from typing import Any, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from bipedjax.config import ConfigError
from bipedjax.config.train import check_devices_spec, check_divisible, resolve_mode

AXIS = "devices"
"""The name of the mesh's one axis (what `lax.pmean` averages over)."""

HOST_DEVICE_FLAG = "--xla_force_host_platform_device_count"


# ---------------------------------------------------------------------------------------------
# Before jax starts: the CPU host's device count
# ---------------------------------------------------------------------------------------------
def physical_cores() -> int:
    """Physical CPU cores of this machine (logical ones where psutil cannot tell)."""
    try:
        import psutil

        return int(psutil.cpu_count(logical=False) or os.cpu_count() or 1)
    except ImportError:  # pragma: no cover - psutil is a dependency
        return int(os.cpu_count() or 1)


def host_device_count(spec) -> int:
    """The XLA host device count for `train.devices` = spec: N, or one per physical core (auto)."""
    return physical_cores() if spec == "auto" else int(spec)


def backend_started() -> bool:
    """Whether jax has started its backend (after which the host device count is fixed)."""
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):  # a jax without the probe: assume not yet
        return False


def set_host_devices(count: int) -> None:
    """Give this process `count` XLA host (CPU) devices: sets XLA_FLAGS' host device count,
    replacing any earlier value. It must run before jax starts its backend; afterwards a
    different count is refused (RuntimeError) and the same count is a no-op."""
    flags = os.environ.get("XLA_FLAGS", "")
    current = re.search(rf"{HOST_DEVICE_FLAG}=(\d+)", flags)
    if current and int(current.group(1)) == count:
        return
    if backend_started():
        import jax

        if jax.local_devices(backend="cpu") and len(jax.local_devices(backend="cpu")) == count:
            return
        raise RuntimeError(f"cannot give this process {count} CPU devices: jax has already started its backend "
                           f"(set XLA_FLAGS={HOST_DEVICE_FLAG}={count} before jax starts)")
    flags = re.sub(rf"\s*{HOST_DEVICE_FLAG}=\d+", "", flags).strip()
    os.environ["XLA_FLAGS"] = f"{flags} {HOST_DEVICE_FLAG}={count}".strip()


# ---------------------------------------------------------------------------------------------
# The layout
# ---------------------------------------------------------------------------------------------
class Layout(NamedTuple):
    """The resolved device layout of a run."""

    mode: str  # "data", "seeds" or "pipeline"
    devices: Tuple[Any, ...]  # the jax devices, in mesh order
    mesh: Any  # jax.sharding.Mesh over `devices`, axis AXIS

    @property
    def size(self) -> int:
        return len(self.devices)

    def sharding(self, spec) -> Any:
        """A NamedSharding of the mesh for a PartitionSpec."""
        from jax.sharding import NamedSharding

        return NamedSharding(self.mesh, spec)


def make_layout(devices: Sequence[Any], mode: str = "data") -> Layout:
    from jax.sharding import Mesh

    return Layout(mode=mode, devices=tuple(devices), mesh=Mesh(np.array(list(devices)), (AXIS,)))


def layout(config) -> Layout:
    """The run's layout: `train.devices` of this process's devices (all of them for auto; every
    process's in a distributed run), `train.parallel` resolved; ConfigError when they do not
    fit."""
    import jax

    t = config.train
    check_devices_spec(t.devices)
    available = jax.devices()
    count = len(available) if t.devices == "auto" else t.devices
    if jax.process_count() > 1 and count != len(available):
        raise ConfigError(f"train.devices: a distributed run spans every process's devices ({len(available)} on "
                          f"{jax.process_count()} processes), got {count}; use auto or {len(available)}")
    if count > len(available):
        kind = available[0].platform
        hint = (f" (a CPU host shows more only when {HOST_DEVICE_FLAG}={count} is in XLA_FLAGS before jax starts: "
                "train.py --devices does it)") if kind == "cpu" else ""
        raise ConfigError(f"train.devices: {count} devices asked for, this process sees {len(available)} "
                          f"{kind} device{'s' if len(available) > 1 else ''}{hint}")
    mode = check_divisible(config, count, resolve_mode(t.parallel, count, t.num_seeds, jax.process_count()))
    if mode == "pipeline" and jax.process_count() > 1:
        raise ConfigError("train.parallel pipeline runs in one process (its actor and learner on 2 of its devices), "
                          "not in a distributed run")
    return make_layout(available[:count], mode)


# ---------------------------------------------------------------------------------------------
# Several processes (hosts)
# ---------------------------------------------------------------------------------------------
PROCESS_ENV = {"coordinator": "JAX_COORDINATOR_ADDRESS", "num_processes": "JAX_NUM_PROCESSES",
               "process_id": "JAX_PROCESS_ID"}
"""The environment variables `distributed_init` reads where its flags are not given (besides the
cluster environments jax detects itself: SLURM, Open MPI, ...)."""


def process_count_hint(num_processes: Optional[int] = None) -> Optional[int]:
    """The process count of a distributed run before jax starts: the flag, else JAX_NUM_PROCESSES,
    else SLURM's task count; None where nothing says."""
    for value in (num_processes, os.environ.get(PROCESS_ENV["num_processes"]), os.environ.get("SLURM_NTASKS")):
        if value not in (None, ""):
            return int(value)
    return None


def distributed_init(coordinator: Optional[str] = None, num_processes: Optional[int] = None,
                     process_id: Optional[int] = None) -> None:
    """Join a distributed run (`jax.distributed.initialize`): the coordinator's host:port, the
    process count and this process's id from the arguments, else from `PROCESS_ENV`'s
    variables, else from what jax detects (SLURM, Open MPI). CPU collectives go through gloo.
    Must run before jax starts its backend."""
    import jax

    coordinator = coordinator or os.environ.get(PROCESS_ENV["coordinator"]) or None
    num_processes = process_count_hint(num_processes)
    if process_id is None and os.environ.get(PROCESS_ENV["process_id"], "") != "":
        process_id = int(os.environ[PROCESS_ENV["process_id"]])
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id)


def is_primary() -> bool:
    """Whether this process writes the run's logs, evaluations and TensorBoard (process 0)."""
    import jax

    return jax.process_index() == 0


def agree(flag: bool) -> bool:
    """Process 0's value of a host-side decision, on every process (one process: `flag`): what
    every process must do alike, such as saving a best checkpoint (orbax's multi-host save needs
    all of them), follows process 0's evaluation."""
    import jax

    if jax.process_count() == 1:
        return bool(flag)
    from jax.experimental import multihost_utils

    return bool(multihost_utils.broadcast_one_to_all(np.int32(flag)))


# ---------------------------------------------------------------------------------------------
# Global arrays on the host
# ---------------------------------------------------------------------------------------------
def to_host(tree):
    """A pytree of (possibly multi-process) global arrays as host numpy arrays, whole."""
    import jax

    if jax.process_count() == 1:
        return jax.device_get(tree)
    from jax.experimental import multihost_utils

    return multihost_utils.process_allgather(tree, tiled=True)


def global_array(x, sharding):
    """A whole array that every process holds alike (host or device) as a global array laid out
    by `sharding`: each process puts only its own devices' shards."""
    import jax

    host = np.asarray(x)
    return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])


def replicated(x, layout: "Layout"):
    """A host array as a global array replicated over the layout's mesh: what every process of a
    distributed run passes alike (the seeds' keys); on one process the array as it is."""
    import jax

    if jax.process_count() == 1:
        return x
    return global_array(x, layout.sharding(jax.sharding.PartitionSpec()))


def local_copy(tree):
    """A pytree of replicated global arrays (a seed's parameters) as single-device arrays on this
    process's first device: what work that one process does alone (evaluation) takes."""
    import jax

    device = jax.local_devices()[0]

    def one(x):
        if not isinstance(x, jax.Array):
            return x
        if not x.is_fully_addressable and not x.sharding.is_fully_replicated:
            # another process holds it (a seed on another host's device): gathered, whole
            from jax.experimental import multihost_utils

            return jax.device_put(np.asarray(multihost_utils.process_allgather(x)), device)
        if len(x.sharding.device_set) > 1:
            if not x.sharding.is_fully_replicated:
                raise ValueError(f"local_copy takes replicated arrays, got one sharded as {x.sharding}")
            x = x.addressable_shards[0].data
        return jax.device_put(x, device)

    return jax.tree.map(one, tree)


def describe(layout: Layout, config) -> str:
    """One line: the devices and how the run uses them."""
    t, n = config.train, layout.size
    kind = layout.devices[0].platform
    head = f"{n} {kind} device{'s' if n > 1 else ''}"
    if n == 1:
        return head
    if layout.mode == "data":
        return (f"{head}, data-parallel: {t.num_envs // n} envs, a {t.replay_capacity // n:,}-row replay shard and "
                f"{config.agent.batch_size // n} of each minibatch of {config.agent.batch_size} per device, "
                "gradients averaged over the devices")
    if layout.mode == "seeds":
        return f"{head}, seeds on the mesh: {t.num_seeds // n} seed{'s' if t.num_seeds // n > 1 else ''} per device"
    return f"{head}, pipeline: the actor on {layout.devices[0]}, the learner on {layout.devices[1]}"
