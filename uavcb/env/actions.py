"""How an agent's action in [0, 1]^4 becomes a target position and an excitation weight.

Two modes (:attr:`uavcb.env.core.EnvConfig.action_mode`):

* ``absolute`` (paper Eq. 11): ``(x, y, z)`` mapped affinely onto the flight box
  ``[-L/2, L/2]^2 x [H_min, H_max]``; "stay where you are" is expressible only by recovering the
  own position from the observation.
* ``displacement`` (beyond the paper): ``(x, y, z)`` is a move of at most ``R`` per axis,
  ``target = clip(start + R sign(u) |u|^p, box)`` with ``u = 2 a - 1``, so ``a = 0.5`` keeps the
  UAV where it is. The exponent ``p >= 1`` (1 = linear) makes the map fine near stay and coarse
  far from it: with ``R = 50 m`` and ``p = 3`` an action 0.05 from 0.5 moves 5 cm, 0.3 from it
  moves 11 m, and the whole box stays reachable.

The weight action ``w`` in [0, 1] gives the excitation weight ``I = 1 - (1 - w)^q`` in both
modes (``weight_exponent`` ``q >= 1``; 1 = the paper's ``I = w``; a larger ``q`` makes full
excitation, the optimum of a sparse array, the broad top of the map). Every component that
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
    """The map between actions in [0, 1] and targets in the flight box (module docstring).

    Args:
        scenario: the flight box.
        mode: ``"absolute"`` or ``"displacement"``.
        displacement_range_m: the largest move per axis ``R`` [m] of the displacement mode.
        displacement_exponent: the exponent ``p >= 1`` of the displacement mode's map.
        weight_exponent: the exponent ``q >= 1`` of the weight map.
    """

    scenario: Scenario
    mode: ActionMode = "absolute"
    displacement_range_m: float = 5.0
    displacement_exponent: float = 1.0
    weight_exponent: float = 1.0

    def __post_init__(self) -> None:
        if self.mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {list(ACTION_MODES)}, got {self.mode!r}")
        if not self.displacement_range_m > 0:
            raise ValueError(f"displacement_range_m must be > 0, got {self.displacement_range_m!r}")
        if not self.weight_exponent >= 1:
            raise ValueError(f"weight_exponent must be >= 1, got {self.weight_exponent!r}")
        if not self.displacement_exponent >= 1:
            raise ValueError(
                f"displacement_exponent must be >= 1, got {self.displacement_exponent!r}"
            )

    def _box(self, like: Tensor) -> tuple[Tensor, Tensor]:
        """``([3], [3])`` lower corner and span of the box, dtype and device of ``like``."""
        low = torch.tensor(self.scenario.box_low, dtype=like.dtype, device=like.device)
        high = torch.tensor(self.scenario.box_high, dtype=like.dtype, device=like.device)
        return low, high - low

    def _weights(self, weight_actions: Tensor) -> Tensor:
        """Excitation weights ``I = 1 - (1 - w)^q`` of weight actions ``w``."""
        if self.weight_exponent == 1:
            return weight_actions
        return 1.0 - (1.0 - weight_actions) ** self.weight_exponent

    def _start(self, start: Tensor | None) -> Tensor:
        if start is None:
            raise ValueError("the displacement action mode needs the start positions")
        return start

    def targets(self, actions: Tensor, start: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Targets ``[..., N, 3]`` [m] and weights ``[..., N]`` of actions ``[..., N, 4]`` in
        [0, 1] taken from positions ``start [..., N, 3]`` [m] (unused by ``absolute``)."""
        low, span = self._box(actions)
        if self.mode == "absolute":
            return low + span * actions[..., :3], self._weights(actions[..., 3])
        start = self._start(start)
        u = 2.0 * actions[..., :3] - 1.0
        move = self.displacement_range_m * u.sign() * u.abs().pow(self.displacement_exponent)
        positions = torch.minimum(torch.maximum(start + move, low), low + span)
        return positions, self._weights(actions[..., 3])

    def actions(self, targets: Tensor, weights: Tensor, start: Tensor | None = None) -> Tensor:
        """Actions ``[..., N, 4]`` in [0, 1] flying from ``start`` to ``targets [..., N, 3]``
        [m] with ``weights [..., N]``: the inverse of :meth:`targets`, each coordinate clipped
        to [0, 1] (a target beyond the displacement range becomes the furthest move toward
        it)."""
        low, span = self._box(targets)
        if self.mode == "absolute":
            scaled = (targets - low) / torch.where(span > 0, span, 1.0)
        else:
            fraction = (targets - self._start(start)) / self.displacement_range_m
            u = fraction.sign() * fraction.abs().clamp(max=1.0).pow(1 / self.displacement_exponent)
            scaled = (u + 1.0) / 2.0
        weight_actions = 1.0 - (1.0 - weights.to(scaled)).clamp(0.0, 1.0) ** (
            1 / self.weight_exponent
        )
        return torch.cat((scaled.clamp(0.0, 1.0), weight_actions.unsqueeze(-1)), dim=-1)
