"""Paper Fig. 5 (``fig:convergence_performance``) and Fig. 6
(``fig:optimization_of_energy_consumption``): learning curves of the five learners, and ours.

Grid: MADDPG, IPPO, MAPPO, HATRPO and HATRPO-UCB with their registry presets (all with the
enhanced observation and the paper's absolute actions, as the paper), and HATRPO-UCB-D (ours,
beyond the paper: cubic displacement actions, the safety layer in training), every seed of
the budget preset.

* ``convergence`` (Fig. 5): the reward versus epoch — on the fixed evaluation task set with
  deterministic actions (``eval/reward``) and of the training batch (``train/reward``,
  smoothed); the paper reports HATRPO-UCB converging first (~750 epochs), HATRPO highest
  (~85), MADDPG lowest (~80). The stay baseline (nobody flies, all I = 1) on the same task
  set is the dashed reference line.
* ``energy`` (Fig. 6): flight energy per UAV on the evaluation tasks (``eval/energy_j`` / N);
  the paper reports HATRPO-UCB lowest, ~700 J per UAV after ~1000 epochs. The same runs as
  ``convergence``: a sweep of both trains them once.
"""

from __future__ import annotations

from uavcb.experiments.learning import learning_study
from uavcb.experiments.stats import CurveFigure
from uavcb.experiments.sweep import Variant
from uavcb.registry import label_of

__all__ = ["CONVERGENCE", "CONVERGENCE_FIGURES", "ENERGY", "ENERGY_FIGURES", "LEARNERS", "VARIANTS"]

LEARNERS: tuple[Variant, ...] = tuple(
    Variant(key=algo, label=label_of(algo), algo=algo)
    for algo in ("maddpg", "ippo", "mappo", "hatrpo", "hatrpo-ucb", "hatrpo-ucb-d")
)
"""The five learners of the paper's comparison (its proposed method last of them) and ours."""

VARIANTS = LEARNERS
"""The grid of both experiments."""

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

CONVERGENCE = learning_study(
    name="convergence",
    description="paper Fig. 5: reward vs epoch of the five learners and HATRPO-UCB-D",
    variants=VARIANTS,
    figures=CONVERGENCE_FIGURES,
)
"""Paper Fig. 5."""

ENERGY = learning_study(
    name="energy",
    description="paper Fig. 6: flight energy per UAV vs epoch (the Fig. 5 runs)",
    variants=VARIANTS,
    figures=ENERGY_FIGURES,
)
"""Paper Fig. 6."""
