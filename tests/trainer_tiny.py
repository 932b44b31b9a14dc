"""The tiny training config shared by the trainer, checkpoint and CLI tests.

Runs that differ only in `config.HOST_FIELDS` (seed, budget, dirs, intervals) share one
compiled program through `trainer.get_train`, so the whole suite compiles the chunk once.
"""

from bipedjax.config import AgentConfig, Config, EnvConfig, TrainConfig

NUM_ENVS = 2
CHUNK = 5  # iterations per chunk
CHUNK_STEPS = NUM_ENVS * CHUNK  # agent steps per chunk


def tiny_config(ckpt_dir, chunks: int = 2, **train) -> Config:
    """2 seeds x 2 envs, 10-step episodes, 32-unit networks, a 64-transition buffer."""
    fields = dict(num_envs=NUM_ENVS, num_seeds=2, total_steps=chunks * CHUNK_STEPS, chunk_iterations=CHUNK,
                  warmup_steps=8, replay_capacity=64, log_interval=CHUNK_STEPS, checkpoint_interval=CHUNK_STEPS,
                  ckpt_dir=str(ckpt_dir), progress=False, tensorboard=False,
                  eval_interval=0)  # evaluation inside training has its own tests
    fields.update(train)
    return Config(
        env=EnvConfig(episode_seconds=0.25),
        agent=AgentConfig(actor_hidden=(32, 32), critic_hidden=(32, 32), batch_size=16),
        train=TrainConfig(**fields),
    )
