"""Shared fixtures: tiny envs, compiled once per session (XLA compile time dominates on CPU)."""

import os
import shutil
import tempfile

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MUJOCO_GL", "egl")
# The tests' programs are tiny and compile far longer than they run: a lower LLVM optimization
# level compiles them about a quarter faster (also in the command lines the tests start).
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip()
# Two XLA host devices (unless XLA_FLAGS sets a count): the tests of the device mesh run 1- and
# 2-device programs in this process (tests/test_devices.py); everything else uses device 0, as
# a one-device process does.
if "xla_force_host_platform_device_count" not in os.environ["XLA_FLAGS"]:
    os.environ["XLA_FLAGS"] += " --xla_force_host_platform_device_count=2"
# One persistent compilation cache for the session: both workers and the command lines the tests
# start (train.py, evaluate.py) compile the same tiny programs, and JAX reads a program compiled by
# another process from it instead of compiling it again. A new folder each session (made by the
# first process, inherited by the workers it starts), removed at its end: a run starts cold.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="bipedjax-tests-jax-cache-")
    os.environ["BIPEDJAX_TESTS_OWN_CACHE"] = os.environ["JAX_COMPILATION_CACHE_DIR"]


import jax
import pytest

from bipedjax import BipedEnv
from bipedjax.config import Config, EnvConfig


class BatchedEnv:
    """An env with its vmapped, jitted reset and step."""

    def __init__(self, env: BipedEnv):
        self.env = env
        self.reset = jax.jit(jax.vmap(env.reset))
        self.step = jax.jit(jax.vmap(env.step))


@pytest.fixture(scope="session")
def short_env() -> BatchedEnv:
    """Default physics and noise, 10-step (0.25 s) episodes, the fixed start pose (no initial
    joint noise: the tests below check that pose)."""
    return BatchedEnv(BipedEnv(Config(env=EnvConfig(episode_seconds=0.25, init_joint_noise=0.0))))


def pytest_unconfigure(config):
    own = os.environ.get("BIPEDJAX_TESTS_OWN_CACHE")
    if own and not hasattr(config, "workerinput"):  # the process that made it (not an xdist worker)
        shutil.rmtree(own, ignore_errors=True)


def with_fields(config, **paths):
    """A copy of `config` with nested fields replaced: with_fields(cfg, **{"env.fall_height": 0.2})."""
    from bipedjax.config.io import replace_path

    for path, value in paths.items():
        config = replace_path(config, path, value)
    return config


