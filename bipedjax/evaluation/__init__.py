"""Evaluation of a policy: rollouts in either engine (`rollout`), episode statistics and torques
(`stats`), the paper's gait classes (`gait`), the in-training score (`score`), the figures
(`plots`), the video (`video`) and evaluate.py's report (`report`)."""
