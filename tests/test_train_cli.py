"""train.py's command line: flat option names, aliases, presets and one-line refusals of bad values
(its end-to-end run is tests/test_evaluate.py's)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import train
from bipedjax.config.io import replace_paths

ROOT = Path(__file__).resolve().parent.parent


def test_flat_names_reach_the_config():
    cfg = train.parse_config(["--num-envs", "8", "--total-steps", "1000", "--ckpt-dir", "runs/x", "--seed", "3",
                              "--reward", "r1", "--num-seeds", "2", "--noise", "none",
                              "--sigma", "0.3", "--env-sigma-range",
                              "--actor-lr", "1e-4", "--updates-per-step", "4", "--save-replay",
                              "--randomize.stds", "friction=0.2", "mass=0.05",
                              "--reward-scales", "forward_velocity=2", "yaw_sq=-1"])
    t = cfg.train
    assert (t.num_envs, t.total_steps, t.ckpt_dir, t.seed, t.num_seeds, t.updates_per_step, t.save_replay) == (
        8, 1000, "runs/x", 3, 2, 4, True)
    assert cfg.reward.name == "r1" and cfg.reward.scales == {"forward_velocity": 2.0, "yaw_sq": -1.0}
    assert cfg.reward.table()["forward_velocity"] == 2.0 and cfg.reward.table()["alive"] == 25.0
    assert (cfg.exploration.noise, cfg.exploration.sigma, cfg.agent.actor_lr) == ("none", 0.3, 1e-4)
    assert cfg.randomize.stds == {"friction": 0.2, "mass": 0.05}
    assert train.parse_config(["--randomize.stds"]).randomize.stds == {}  # no values: no parameter noise
    assert train.parse_config(["--reward=r2"]).reward.name == "r2"
    dotted = train.parse_config(["--train.num-envs", "4", "--agent.tau=0.01", "--exploration.sigma", "0.2",
                                 "--exploration.env-sigma-range"])
    assert (dotted.train.num_envs, dotted.agent.tau, dotted.exploration.sigma) == (4, 0.01, 0.2)
    assert cfg.exploration.env_sigma_range == dotted.exploration.env_sigma_range == ()


def test_a_sigma_the_mixed_exploration_would_ignore_is_refused():
    with pytest.raises(train.UsageError, match="changes nothing while exploration.env_sigma_range"):
        train.parse_config(["--sigma", "0.3"])
    # with a range of its own it is taken; the paper's single sigma stays
    assert train.parse_config(["--sigma", "0.3", "--env-sigma-range", "0.05", "0.5"]).exploration.sigma == 0.3
    assert train.parse_config(["--preset", "paper", "--sigma", "0.3"]).exploration.sigma == 0.3


def test_help_documents_options(capsys):
    with pytest.raises(SystemExit) as exit_:
        train.parse_config(["--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    for flag in ("--num-envs", "--total-steps", "--ckpt-dir", "--seed", "--num-seeds", "--resume", "--noise",
                 "--sigma", "--actor-lr", "--reward.name", "--env.episode-seconds", "--save-replay"):
        assert flag in out, flag
    assert "Number of parallel envs" in out  # field docstrings are the help


@pytest.mark.parametrize("argv, words", [
    (["--num-envs", "-3"], "num_envs"),
    (["--num-envs", "abc"], "--num-envs"),
    (["--reward", "r9"], "r9"),
    (["--actor-lr", "nan"], "actor_lr"),
    (["--reward-scales", "alive=inf"], "alive"),
    (["--reward-scales", "speed=1"], "speed"),
    (["--reward-scales", "alive"], "NAME=VALUE"),
    (["--randomize.stds", "gravity=0.1"], "gravity"),
    (["--noise", "pink"], "pink"),
    (["--bogus", "1"], "bogus"),
    (["--discount", "1.5"], "discount"),
    (["--actor-hidden", "0"], "actor_hidden"),
    (["--lr-anneal-to", "1.5"], "lr_anneal_to"),
    (["--lr-anneal-steps", "0"], "lr_anneal_steps"),
    (["--resume", "/nonexistent/ckpt"], "/nonexistent/ckpt"),
])
def test_bad_values_give_one_line_and_exit_2(argv, words, capsys):
    assert train.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("train.py: ")
    assert words in err and "Traceback" not in err


def _run(args, **kw):
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}  # conftest's XLA_FLAGS included
    return subprocess.run([sys.executable, str(ROOT / "train.py"), *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, **kw)


@pytest.mark.e2e
def test_bad_value_in_a_real_process():
    proc = _run(["--num-envs", "0"], timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("train.py: ") and "Traceback" not in proc.stderr


def test_preset_paper_gives_the_papers_settings_and_flags_still_apply():
    from bipedjax.config.presets import preset

    cfg = train.parse_config(["--preset", "paper"])
    assert cfg == replace_paths(preset("paper"), train.CLI_DEFAULTS)
    assert (cfg.agent.algo, cfg.reward.name, cfg.agent.actor_hidden) == ("ddpg", "r3", (400, 300))
    tweaked = train.parse_config(["--preset=paper", "--num-envs", "8", "--reward", "r1"])
    assert (tweaked.train.num_envs, tweaked.reward.name, tweaked.agent.algo) == (8, "r1", "ddpg")
    with pytest.raises(Exception, match="unknown preset 'fast'"):
        train.parse_config(["--preset", "fast"])
    with pytest.raises(train.UsageError, match="--preset cannot be combined with --resume"):
        train.parse_config(["--preset", "paper", "--resume", "ckpt/"])


def test_train_py_spreads_over_the_machine_by_default():
    """train.py's default is the machine's devices (the pipeline on this 2-core CPU); the
    library's Config() stays one device; --devices 1 is the one-device program."""
    from bipedjax.config import Config

    assert train.parse_config([]).train.devices == "auto" and Config().train.devices == 1
    assert train.parse_config(["--devices", "1"]).train.devices == 1
    assert train.CLI_DEFAULTS == {"train.devices": "auto"}
