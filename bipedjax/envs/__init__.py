"""The biped and its task in two engines: the robot (`robot`), the reward terms (`rewards`), the
parameter-space noise (`randomize`), the task both engines share (`task`), the batched MJX env
(`env.BipedEnv`) and the MuJoCo C Gymnasium env (`gym.BipedGymEnv`, `bipedjax/Biped-v0`)."""
