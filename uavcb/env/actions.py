"""How an agent's action in [0, 1]^4 becomes a target position and an excitation weight.

Two modes (:attr:`uavcb.env.core.EnvConfig.action_mode`):

* ``absolute`` (paper Eq. 11): ``(x, y, z)`` mapped affinely onto the flight box
  ``[-L/2, L/2]^2 x [H_min, H_max]``; "stay where you are" is expressible only by recovering the
  own position from the observation.
* ``displacement`` (beyond the paper): ``(x, y, z)`` is a move of at most ``R`` per axis,
  ``target = clip(start + R (2 a - 1), box)``, so ``a = 0.5`` keeps the UAV where it is.

The weight action ``I`` in [0, 1] is the excitation weight in both modes. Every component that
turns targets into actions (the fixed baselines, the optimisers, the safety layer's action form)
uses :class:`ActionMap`, so that the two directions can never disagree.

Shapes: actions ``[..., N, 4]``, positions ``[..., N, 3]`` [m], weights ``[..., N]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor

from uavcb.scenario import Scenario

__all__ = ["ACTION_MODES", "ActionMode", "ActionMap"]

ActionMode = Literal["absolute", "displacement"]
ACTION_MODES: tuple[ActionMode, ...] = ("absolute", "displacement")


@dataclass(frozen=True)
class ActionMap:
    """The affine map between actions in [0, 1] and targets in the flight box.

    Args:
        scenario: the flight box.
        mode: ``"absolute"`` or ``"displacement"``.
        displacement_range_m: the largest move per axis ``R`` [m] of the displacement mode.
    """

    scenario: Scenario
    mode: ActionMode = "absolute"
    displacement_range_m: float = 5.0

    def __post_init__(self) -> None:
        if self.mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {list(ACTION_MODES)}, got {self.mode!r}")
        if not self.displacement_range_m > 0:
            raise ValueError(f"displacement_range_m must be > 0, got {self.displacement_range_m!r}")

    def _box(self, like: Tensor) -> tuple[Tensor, Tensor]:
        """``([3], [3])`` lower corner and span of the box, dtype and device of ``like``."""
        low = torch.tensor(self.scenario.box_low, dtype=like.dtype, device=like.device)
        high = torch.tensor(self.scenario.box_high, dtype=like.dtype, device=like.device)
        return low, high - low

    def _start(self, start: Tensor | None) -> Tensor:
        if start is None:
            raise ValueError("the displacement action mode needs the start positions")
        return start

    def targets(self, actions: Tensor, start: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Targets ``[..., N, 3]`` [m] and weights ``[..., N]`` of actions ``[..., N, 4]`` in
        [0, 1] taken from positions ``start [..., N, 3]`` [m] (unused by ``absolute``)."""
        low, span = self._box(actions)
        if self.mode == "absolute":
            return low + span * actions[..., :3], actions[..., 3]
        start = self._start(start)
        move = self.displacement_range_m * (2.0 * actions[..., :3] - 1.0)
        positions = torch.minimum(torch.maximum(start + move, low), low + span)
        return positions, actions[..., 3]

    def actions(self, targets: Tensor, weights: Tensor, start: Tensor | None = None) -> Tensor:
        """Actions ``[..., N, 4]`` in [0, 1] flying from ``start`` to ``targets [..., N, 3]``
        [m] with ``weights [..., N]``: the inverse of :meth:`targets`, each coordinate clipped
        to [0, 1] (a target beyond the displacement range becomes the furthest move toward
        it)."""
        low, span = self._box(targets)
        if self.mode == "absolute":
            scaled = (targets - low) / torch.where(span > 0, span, 1.0)
        else:
            scaled = (targets - self._start(start)) / (2.0 * self.displacement_range_m) + 0.5
        return torch.cat((scaled.clamp(0.0, 1.0), weights.unsqueeze(-1).to(scaled)), dim=-1)
