"""Paper Fig. 9 (``fig:hyperparameter_setting``): HATRPO-UCB's critic loss under different
hyperparameters.

One axis at a time around the paper's setting (Adam, critic learning rate 0.005, KL threshold
0.001, 2 x 64 neurons): the critic optimiser (SGD, AdaGrad, RMSProp, Adam; Fig. 9a), the critic
learning rate (0.5 ... 0.0005; Fig. 9b), the KL threshold delta (0.1 ... 0.0001; Fig. 9c) and
the hidden widths of actors and critics (32 ... 256; Fig. 9d). The metric is the critic loss
(``losses/value_loss``, smoothed), as in the paper; the value equal to the preset's own
setting shares its run with the other experiments.
"""

from __future__ import annotations

from dataclasses import dataclass

from uavcb.experiments.grid import Variant
from uavcb.experiments.learning import CurveFigure, LearningStudy

__all__ = ["AXES", "FIGURES", "HYPERPARAMETERS", "VARIANTS", "Axis"]


@dataclass(frozen=True, kw_only=True)
class Axis:
    """One hyperparameter and the values compared."""

    panel: str
    """Subfigure letter and what varies (file stem and title)."""
    what: str
    """What varies, plural (title)."""
    field: str
    """Field of the HATRPO-UCB learner config (``learner.<field>``)."""
    values: tuple[tuple[str, str], ...]
    """``(override value, legend label)`` pairs, in legend order."""


AXES: tuple[Axis, ...] = (
    Axis(
        panel="a_optimizer",
        what="critic optimisers",
        field="critic_optimizer",
        values=(("sgd", "SGD"), ("adagrad", "AdaGrad"), ("rmsprop", "RMSProp"), ("adam", "Adam")),
    ),
    Axis(
        panel="b_learning_rate",
        what="critic learning rates",
        field="critic_lr",
        values=tuple((value, f"lr = {value}") for value in ("0.5", "0.05", "0.005", "0.0005")),
    ),
    Axis(
        panel="c_kl_threshold",
        what="KL thresholds",
        field="max_kl",
        values=tuple((value, f"KL = {value}") for value in ("0.1", "0.01", "0.001", "0.0001")),
    ),
    Axis(
        panel="d_neurons",
        what="numbers of neurons",
        field="hidden_sizes",
        values=tuple((f"[{w},{w}]", f"{w} neurons") for w in (32, 64, 128, 256)),
    ),
)
"""The four panels of Fig. 9."""

VARIANTS: tuple[Variant, ...] = tuple(
    Variant(
        key=f"{axis.field}={value}",
        label=label,
        algo="hatrpo-ucb",
        overrides=(f"learner.{axis.field}={value}",),
    )
    for axis in AXES
    for value, label in axis.values
)
"""Every value of every axis (one cell per seed each; shared where equal to the preset)."""

FIGURES: tuple[CurveFigure, ...] = tuple(
    CurveFigure(
        stem=f"fig9{axis.panel}",
        metric="losses/value_loss",
        ylabel="Critic loss (normalised targets)",
        title=f"Critic loss under different {axis.what} (paper Fig. 9{axis.panel[0]})",
        variants=tuple(f"{axis.field}={value}" for value, _ in axis.values),
        smooth=0.02,
        log_y=True,
    )
    for axis in AXES
)
"""Fig. 9a-d."""

HYPERPARAMETERS = LearningStudy(
    name="hyperparameters",
    description="paper Fig. 9: critic loss vs optimiser, learning rate, KL, width",
    variants=VARIANTS,
    figures=FIGURES,
)
"""Paper Fig. 9."""
