"""The learners: networks (`networks`), action noise (`noise`), the replay buffer (`replay`),
observation normalization (`normalizer`), optimizers and the agent-step clock (`optimizers`), the
pure losses of DDPG, TD3 and td3c51 (`losses`) and the update built from them (`learner`)."""
