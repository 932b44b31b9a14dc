"""train.py --distributed: two local processes joined through jax.distributed.initialize on
127.0.0.1 train a tiny data-parallel run to completion (the gradients averaged across the
processes through gloo) and write its checkpoints, which one process then resumes; the
distributed flags' one-line refusals."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

import train
from bipedjax import checkpoint

ROOT = Path(__file__).resolve().parent.parent
TINY = ["--num-envs", "2", "--chunk-iterations", "5", "--warmup-steps", "8", "--replay-capacity", "64",
        "--actor-hidden", "32", "32", "--critic-hidden", "32", "32", "--batch-size", "16",
        "--env.episode-seconds", "0.25", "--no-progress", "--no-tensorboard", "--checkpoint-interval", "10"]


def test_process_flags_are_train_pys_own():
    argv, processes = train.process_flags(["--num-envs", "4", "--distributed", "--coordinator", "10.0.0.1:1234",
                                           "--num-processes=2", "--process-id", "1"])
    assert argv == ["--num-envs", "4"]
    assert processes == train.Processes("10.0.0.1:1234", 2, 1)
    assert train.process_flags(["--num-envs", "4"]) == (["--num-envs", "4"], None)
    assert train.process_flags(["--distributed"])[1] == train.Processes(None, None, None)  # the environment's


@pytest.mark.parametrize("argv, words", [
    (["--process-id", "1"], "--process-id is a flag of a distributed run: add --distributed"),
    (["--distributed", "--num-processes", "0"], "--num-processes must be a positive integer, got '0'"),
    (["--distributed", "--process-id", "x"], "--process-id must be a non-negative integer"),
    (["--distributed", "--num-processes", "2", "--devices", "3"], "--devices 3 must be a multiple of the 2 processes"),
])
def test_bad_distributed_flags_give_one_line(argv, words, capsys, monkeypatch):
    monkeypatch.delenv("JAX_NUM_PROCESSES", raising=False)
    monkeypatch.delenv("SLURM_NTASKS", raising=False)
    assert train.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and "Traceback" not in err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.e2e
def test_two_processes_train_and_one_resumes(tmp_path):
    ckpt = tmp_path / "ckpt"
    port = _free_port()
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    for name in ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID"):
        env.pop(name, None)
    common = [sys.executable, str(ROOT / "train.py"), *TINY, "--total-steps", "20", "--ckpt-dir", str(ckpt),
              "--save-replay", "--devices", "2", "--parallel", "data", "--distributed",
              "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2"]
    procs = [subprocess.Popen(common + ["--process-id", str(i)], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for i in range(2)]
    outs = []
    try:
        for p in procs:
            outs.append(p.communicate(timeout=600))
    finally:
        for p in procs:
            p.kill()
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err[-3000:]
    primary, other = outs[0][1], outs[1][1]
    assert "devices: 2 cpu devices, data-parallel" in primary and "step 20" in primary
    assert "step 20" not in other and "replay buffer" not in other  # only process 0 prints and logs
    assert checkpoint.latest_step(ckpt) == 20 and (ckpt / "metrics.jsonl").is_file()
    assert checkpoint.saved_layout(ckpt, 20) == {"devices": 2, "parallel": "data", "replay_shards": 2}

    # one process, one device: the state restored onto it, the two replay shards re-laid into one
    resumed = subprocess.run([sys.executable, str(ROOT / "train.py"), "--resume", str(ckpt), "--total-steps", "30",
                              "--devices", "1"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "resumed" in resumed.stderr and "re-laid from the saving run's 2 device shard(s) onto 1" in resumed.stderr
    assert checkpoint.latest_step(ckpt) == 30

    # the 2-process checkpoint's policy, loaded by a process with one device (evaluate.py's way)
    code = (f"from bipedjax import load_policy; policy, _ = load_policy({str(ckpt)!r}, 20); "
            "import numpy as np; print(policy.step, np.asarray(policy(np.zeros((1, 29), np.float32))).shape)")
    one = {**env, "XLA_FLAGS": "--xla_backend_optimization_level=0 --xla_force_host_platform_device_count=1"}
    loaded = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=one, capture_output=True, text=True,
                            timeout=300)
    assert loaded.returncode == 0, loaded.stderr[-3000:]
    assert loaded.stdout.split()[-3:] == ["20", "(1,", "6)"]
