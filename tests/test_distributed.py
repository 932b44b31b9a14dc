"""train.py --distributed: two local processes joined through jax.distributed.initialize on
127.0.0.1 train a tiny data-parallel run to completion (the gradients averaged across the
processes through gloo) and write one checkpoint, which one process then reads whole; the
distributed flags' one-line refusals."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

import train
from bipedjax import load_policy
from bipedjax.agents.replay import ReplayState, relay_shards
from bipedjax.runs import checkpoint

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


def _train_on_two_processes(common, env, attempts=3):
    """Both processes' (returncode, stderr), on a free port: the port is probed free, then bound by
    process 0's coordinator, and another process may take it in between; such a start is retried
    on another port, any other failure is returned as it is."""
    for _ in range(attempts):
        port = _free_port()
        procs = [subprocess.Popen(common + ["--coordinator", f"127.0.0.1:{port}", "--process-id", str(i)], cwd=ROOT,
                                  env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for i in range(2)]
        try:
            outs = [p.communicate(timeout=600)[1] for p in procs]
        finally:
            for p in procs:
                p.kill()
        taken = ("address already in use", "failed to add port", "unable to bind")  # gRPC's words for a bound port
        if not any(words in err.lower() for err in outs for words in taken):
            return [(p.returncode, err) for p, err in zip(procs, outs)]
    raise AssertionError(f"no free port for the coordinator in {attempts} attempts")


@pytest.mark.e2e
def test_two_processes_train_and_their_checkpoint_reads_back_in_one(tmp_path):
    ckpt = tmp_path / "ckpt"
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    for name in ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID"):
        env.pop(name, None)
    common = [sys.executable, str(ROOT / "train.py"), *TINY, "--total-steps", "20", "--ckpt-dir", str(ckpt),
              "--save-replay", "--devices", "2", "--parallel", "data", "--distributed", "--num-processes", "2"]
    (code0, primary), (code1, other) = _train_on_two_processes(common, env)
    assert code0 == 0, primary[-3000:]
    assert code1 == 0, other[-3000:]
    assert "devices: 2 cpu devices, data-parallel" in primary and "step 20" in primary
    assert "step 20" not in other and "replay buffer" not in other  # only process 0 prints and logs
    assert checkpoint.latest_step(ckpt) == 20 and (ckpt / "metrics.jsonl").is_file()
    assert checkpoint.saved_layout(ckpt, 20) == {"devices": 2, "parallel": "data", "replay_shards": 2}

    # each process wrote its own shards of one global checkpoint: one process reads it whole, the
    # policy (evaluate.py's way) and the replay buffer's two rings, re-laid into one (a resume's way;
    # the resume itself onto another device count is tests/test_devices.py's)
    policy, config = load_policy(ckpt)
    assert policy.step == 20 and np.asarray(policy(np.zeros((1, 29), np.float32))).shape == (1, 6)
    _, _, replay = checkpoint.restore_state(ckpt, 20, replay_template=jax.tree.map(
        lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), checkpoint.saved_abstract(ckpt, 20, "replay")))
    assert int(np.asarray(replay["size"])) == 20 // 2  # each ring holds its process's envs' transitions
    rows = relay_shards(ReplayState(data=replay["data"], insert_position=replay["insert_position"],
                                    size=replay["size"]), config.train.num_envs, 2, 1)
    assert int(rows.size) == 20
