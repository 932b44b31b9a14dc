"""brax's own trainers run on BipedEnv (it implements brax's Env interface)."""

import functools

import numpy as np

from bipedjax import BipedEnv
from bipedjax.config import Config, EnvConfig


def test_brax_sac_trains_a_few_steps():
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac

    # brax wraps the env in its own EpisodeWrapper/AutoResetWrapper, so our own reset is off.
    env = BipedEnv(Config(env=EnvConfig(episode_seconds=0.25)), auto_reset=False)
    progress = []
    make_policy, params, metrics = sac.train(
        environment=env,
        num_timesteps=64,
        episode_length=10,
        num_envs=4,
        num_eval_envs=2,
        batch_size=8,
        min_replay_size=16,
        max_replay_size=256,
        grad_updates_per_step=1,
        num_evals=2,
        seed=0,
        network_factory=functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=(16, 16)),
        progress_fn=lambda step, m: progress.append((step, m)),
    )
    assert progress and np.isfinite(float(metrics["eval/episode_reward"]))
    assert callable(make_policy(params, deterministic=True))
