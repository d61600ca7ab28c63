"""Paper Fig. 5 (``fig:convergence_performance``) and Fig. 6
(``fig:optimization_of_energy_consumption``): learning curves of the five learners, and ours.

Grid: MADDPG, IPPO, MAPPO, HATRPO and HATRPO-UCB with their registry presets (all with the
enhanced observation and the paper's absolute actions, as the paper), and HATRPO-UCB-D (ours,
beyond the paper: cubic displacement actions, the safety layer in training), every seed of
the budget.

* ``convergence`` (Fig. 5): the reward versus epoch — on the fixed evaluation task set with
  deterministic actions (``eval/reward``) and of the training batch (``train/reward``,
  smoothed); the paper reports HATRPO-UCB converging first (~750 epochs), HATRPO highest
  (~85), MADDPG lowest (~80). The stay baseline (nobody flies, all I = 1) on the same task
  set is the dashed line.
* ``energy`` (Fig. 6): flight energy per UAV on the evaluation tasks (``eval/energy_j`` / N);
  the paper reports HATRPO-UCB lowest, ~700 J per UAV after ~1000 epochs. The same runs as
  ``convergence``: a sweep of both trains them once.
"""

from __future__ import annotations

from uavcb.experiments.grid import Variant, algorithm_variants
from uavcb.experiments.learning import CurveFigure, LearningStudy
from uavcb.registry import COMPARED_LEARNERS

__all__ = ["CONVERGENCE", "CONVERGENCE_FIGURES", "ENERGY", "ENERGY_FIGURES", "VARIANTS"]

VARIANTS: tuple[Variant, ...] = algorithm_variants(COMPARED_LEARNERS)
"""The grid of both figures: the five learners of the paper's comparison and ours."""

CONVERGENCE_FIGURES: tuple[CurveFigure, ...] = (
    CurveFigure(
        stem="fig5_convergence_eval_reward",
        metric="eval/reward",
        ylabel="Reward per agent (evaluation tasks)",
        title="Convergence of different methods (paper Fig. 5), deterministic policy",
        baselines=("stay",),
    ),
    CurveFigure(
        stem="fig5_convergence_train_reward",
        metric="train/reward",
        ylabel="Reward per agent (training batch)",
        title="Convergence of different methods (paper Fig. 5), training episodes",
        smooth=0.02,
    ),
)
"""Fig. 5: reward versus epoch."""

ENERGY_FIGURES: tuple[CurveFigure, ...] = (
    CurveFigure(
        stem="fig6_energy",
        metric="eval/energy_j",
        ylabel="Flight energy per UAV (J)",
        title="Energy consumption of different methods (paper Fig. 6)",
        per_uav=True,
    ),
)
"""Fig. 6: flight energy per UAV versus epoch."""

CONVERGENCE = LearningStudy(
    name="convergence",
    description="paper Fig. 5: reward vs epoch of the five learners and HATRPO-UCB-D",
    variants=VARIANTS,
    figures=CONVERGENCE_FIGURES,
)
"""Paper Fig. 5."""

ENERGY = LearningStudy(
    name="energy",
    description="paper Fig. 6: flight energy per UAV vs epoch (the Fig. 5 runs)",
    variants=VARIANTS,
    figures=ENERGY_FIGURES,
)
"""Paper Fig. 6."""
