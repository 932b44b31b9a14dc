"""The built-in experiments: `python experiment.py NAME` (`experiment.py --list`).

  recipe       the default run over seeds 0-4: what the README states the default run gives
  c1-rewards   the paper's claim that r3 gives a better gait than r1 and r2 (default learner)
  c2-agents    Fig. 14: DDPG with r2 against TD3 with r1, at the paper's learner settings and at
               the project's recipe
  c3-noise     parameter-space noise makes the policy robust: noise on, off, and on with the body
               dimension terms, each under the full perturbation set
  c4-stats     Fig. 5's reward statistics (mean 16.03, median 8.86, std 29.83, min -141.24,
               max 150.57) of the paper's setting (`--preset paper` with r2: Fig. 5's mean is
               Fig. 14's DDPG-with-r2 run)

Each runs at the default run's budget; an arm of the default preset without overrides is the
default recipe, which the store trains once for every experiment that uses it. Their committed
results are under experiments/claims/<name>/.
"""

from __future__ import annotations

import json
from typing import Dict, Tuple

from bipedjax.config import NOISE_KINDS, RandomizeConfig
from bipedjax.experiments.spec import Arm, Experiment, Perturbation, Protocol

BUDGET = 2_000_000
"""Agent steps per seed: the default run's (`TrainConfig.total_steps`)."""

CLAIM_SEEDS = (0, 1, 2, 3)
"""Seeds per arm of the claim experiments: four, not the minimum three. With `--devices 2` four
seeds are two per device in one program, while a third seed would run alone after the first
two: on 2 cores four train in about 1.25 times the wall-clock of three (r3-sweep2's and c1-rewards'
arms: 31 and 35 minutes for the four)."""


def _scale(kind: str, label: str, factors) -> Tuple[Perturbation, ...]:
    return tuple(Perturbation(f"{label} x{f:g}", label, f, (f"physics.{kind}={f}",), baseline_size=1.0)
                 for f in factors)


def _dimension_noise(stds) -> Tuple[Perturbation, ...]:
    """Leg lengths, foot and torso sizes drawn per episode with this std (off in training by default)."""
    return tuple(Perturbation(f"body dimensions std {s:g}", "body dimensions", s,
                              (f"randomize.stds.leg_length={s}", f"randomize.stds.foot_size={s}",
                               f"randomize.stds.torso_size={s}"),
                              baseline_size=0.0, unit="std of the relative size noise")
                 for s in stds)


FULL_PERTURBATIONS = (_scale("friction", "friction", (0.5, 0.7, 1.5, 2.0))
                      + _scale("contact_stiffness", "contact stiffness", (0.5, 2.0))
                      + _scale("contact_damping", "contact damping", (0.5, 2.0))
                      + _scale("mass", "link masses", (0.8, 1.25))
                      + _dimension_noise((0.1, 0.2)))
"""At and beyond the training noise (std 0.1 on contact stiffness, damping and friction; none on
masses and dimensions by default): a factor on every episode's drawn value, or a dimension noise."""
SHORT_PERTURBATIONS = _scale("friction", "friction", (0.5,)) + _scale("mass", "link masses", (1.25,)) \
    + _dimension_noise((0.1,))
"""Three of them, for the experiments whose question is not robustness."""

DEFAULT = Arm("default", description="the default recipe (train.py on defaults)")

RECIPE_OF_C2_C3 = "default-2026-12-17"
"""The recipe claims C2 (its recipe arms) and C3 were measured on: the default of that day, a
frozen preset. Their committed results are its runs; rerun on today's default, they are other
experiments (C3 on the robustness suite: the robustness issue)."""

DEFAULT_NOISE = (f"randomize.stds={json.dumps(RandomizeConfig().stds)}",
                 f"randomize.min_scale={RandomizeConfig().min_scale}", f"randomize.max_scale={RandomizeConfig().max_scale}")
"""Evaluation overrides that set every arm's parameter noise to the default's (std 0.1 on contact
stiffness, damping and friction; no mass or body-dimension noise), so that arms trained with
other noise are tested on the same physics."""


def _protocol(perturbations=SHORT_PERTURBATIONS, overrides=()) -> Protocol:
    return Protocol(episodes=50, seed=0, perturbations=perturbations, overrides=overrides)


EXPERIMENTS: Dict[str, Experiment] = {
    "recipe": Experiment(
        name="recipe", description="The default run (`python train.py --seed k`) over seeds 0-4.",
        arms=(DEFAULT,), seeds=(0, 1, 2, 3, 4), total_steps=BUDGET, protocol=_protocol()),
    "c1-rewards": Experiment(
        name="c1-rewards",
        description="Claim C1 (the paper): r3 gives a better gait than r1 and r2. The default learner with "
                    "each of the paper's rewards, each named (a new default reward leaves the claim's arms).",
        arms=(Arm("r1", {"reward.name": "r1"}, description="the default learner with the paper's r1"),
              Arm("r2", {"reward.name": "r2"}),
              Arm("r3", {"reward.name": "r3-tuned"}, description="r3 with its speed term capped and the "
                                                                 "swing-phase term (its tuned table)")),
        seeds=CLAIM_SEEDS, total_steps=BUDGET, protocol=_protocol(), pairs=(("r3", "r1"), ("r3", "r2"), ("r2", "r1"))),
    "c2-agents": Experiment(
        name="c2-agents",
        description="Claim C2 (the paper's Fig. 14): DDPG with r2 reaches a mean reward of 16.03, TD3 with r1 "
                    "15.04. Both at the paper's learner settings (`--preset paper`: DDPG of Table 1, 400-300, "
                    "Adam 1e-3, the MathWorks reset) and both at the project's recipe.",
        arms=(Arm("ddpg-r2-paper", {"reward.name": "r2"}, preset="paper"),
              Arm("td3-r1-paper", {"reward.name": "r1", "agent.algo": "td3"}, preset="paper"),
              Arm("ddpg-r2-recipe", {"reward.name": "r2", "agent.algo": "ddpg"}, preset=RECIPE_OF_C2_C3),
              Arm("td3-r1-recipe", {"reward.name": "r1"}, preset=RECIPE_OF_C2_C3,
                  description="the recipe of 2026-12-17 (TD3) with the paper's r1")),
        seeds=CLAIM_SEEDS, total_steps=BUDGET, protocol=_protocol(),
        pairs=(("ddpg-r2-paper", "td3-r1-paper"), ("ddpg-r2-recipe", "td3-r1-recipe"))),
    "c3-noise": Experiment(
        name="c3-noise",
        description="Claim C3 (the paper): parameter-space noise makes the policy robust. The default recipe "
                    "with parameter noise on (contact stiffness, damping, friction; the default), off, and on "
                    "with the body-dimension terms (leg lengths, foot and torso sizes, masses), each evaluated "
                    "over the full perturbation set. Every arm is tested on the default's parameter noise "
                    "(DEFAULT_NOISE), the perturbations on top of it.",
        arms=(Arm("noise-on", preset=RECIPE_OF_C2_C3, description="the recipe of 2026-12-17"),
              Arm("noise-off", {"randomize.stds": {}}, preset=RECIPE_OF_C2_C3),
              Arm("noise-on-dims", {"randomize.stds": {kind: 0.1 for kind in NOISE_KINDS}}, preset=RECIPE_OF_C2_C3)),
        seeds=CLAIM_SEEDS, total_steps=BUDGET,
        protocol=_protocol(FULL_PERTURBATIONS, overrides=DEFAULT_NOISE),
        pairs=(("noise-on", "noise-off"), ("noise-on-dims", "noise-on"))),
    "c4-stats": Experiment(
        name="c4-stats",
        description="Claim C4 (the paper's Fig. 5): the episode reward statistics of the paper's setting, mean "
                    "16.03, median 8.86, std 29.83, min -141.24, max 150.57, here with intervals over seeds. "
                    "Fig. 5's mean is Fig. 14's DDPG-with-r2 mean (16.03), so its run is DDPG with r2 at the "
                    "paper's settings: c2-agents' ddpg-r2-paper arm, trained once for both.",
        arms=(Arm("ddpg-r2-paper", {"reward.name": "r2"}, preset="paper",
                  description="--preset paper with r2 (DDPG of Table 1, 400-300, the MathWorks reset)"),),
        seeds=CLAIM_SEEDS, total_steps=BUDGET, protocol=_protocol()),
}
"""The built-in experiments by name."""

PAPER_FIG5 = {"mean": 16.03, "median": 8.86, "std": 29.83, "min": -141.24, "max": 150.57}
"""The paper's reward statistics of its DDPG agent's training episodes (Fig. 5)."""

PAPER_VALUES: Dict[str, Dict[str, Dict[str, float]]] = {
    "c2-agents": {"ddpg-r2-paper": {"train_reward_mean": 16.03}, "td3-r1-paper": {"train_reward_mean": 15.04}},
    "c4-stats": {"ddpg-r2-paper": {f"train_reward_{stat}": v for stat, v in PAPER_FIG5.items()}},
}
"""The paper's figures beside ours in a built-in experiment's report: {experiment: {arm: {metric
key: value}}}. The paper's mean rewards (Fig. 14's 16.03 and 15.04, Fig. 5's statistics) are over
the training episodes of its one MATLAB run, so they stand beside our training episodes' statistics."""
