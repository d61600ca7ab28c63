"""The one registry of algorithms: name -> config factory, builder and preset overrides.

An entry is data: which learner class, which config dataclass with which field values, and which
run-level overrides (e.g. the env's global state) define the named algorithm. The fixed
baselines (the geometric LAA and RAA, and stay) are entries too, not trainable, so that
evaluation treats them like the learners. ``uavcb list`` prints the registry;
``uavcb train --algo NAME`` and ``uavcb evaluate NAME`` look it up here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import torch

from uavcb.algos.base import EnvSpec, Learner
from uavcb.algos.hatrpo import HATRPO, HATRPOConfig
from uavcb.algos.maddpg import MADDPG, MADDPGConfig
from uavcb.algos.ppo import PPO, PPOConfig
from uavcb.baselines.formation import FormationConfig, FormationPolicy, StayConfig, StayPolicy

__all__ = [
    "ALGORITHMS",
    "COMPARED_LEARNERS",
    "PAPER_LEARNERS",
    "AlgorithmSpec",
    "get_algorithm",
    "label_of",
]


@dataclass(frozen=True)
class AlgorithmSpec:
    """A named, configured learner."""

    name: str
    """Registry name (``--algo``)."""
    label: str
    """Display name in tables and figure legends (e.g. ``"HATRPO-UCB"``)."""
    description: str
    """One line for ``uavcb list``."""
    learner: Callable[..., Learner]
    """``learner(spec, config, seed=, device=, dtype=)``; ``seed`` is one int, or one per run
    for a ``batched`` learner."""
    config_factory: Callable[[], Any]
    """The learner's config with this entry's values."""
    overrides: dict[str, Any] = field(default_factory=dict)
    """Run-config overrides (nested dict), e.g. the env's observation and global state."""
    trainable: bool = True
    """False for fixed policies (formations): evaluated, never trained."""

    @property
    def batched(self) -> bool:
        """True for learners that train R runs (seeds) at once on stacked parameters: what the
        learner class says (``batched``), so no entry can lose it."""
        return bool(getattr(self.learner, "batched", False))

    def build(
        self,
        spec: EnvSpec,
        config: Any,
        *,
        seed: int | tuple[int, ...],
        device: torch.device | str,
        dtype: torch.dtype,
    ) -> Learner:
        """Instantiate the learner."""
        return self.learner(spec, config, seed=seed, device=device, dtype=dtype)


_DISPLACEMENT_ENV: dict[str, Any] = {
    "observation": "enhanced",
    "global_state": "agent_specific",
    "action_mode": "displacement",
    "displacement_range_m": 50.0,
    "displacement_exponent": 3.0,
    "weight_exponent": 3.0,
    "enforce_separation": True,
}
"""HATRPO-UCB-D's env: cubic displacement actions and weights, the C5 layer in training."""


def _entries() -> dict[str, AlgorithmSpec]:
    specs = [
        AlgorithmSpec(
            name="hatrpo-ucb",
            label="HATRPO-UCB",
            description="HATRPO-UCB (paper): Beta policy, enhanced observation, agent-specific "
            "global state",
            learner=HATRPO,
            config_factory=lambda: HATRPOConfig(policy="beta"),
            overrides={"env": {"observation": "enhanced", "global_state": "agent_specific"}},
        ),
        AlgorithmSpec(
            name="hatrpo-ucb-d",
            label="HATRPO-UCB-D",
            description="ours: HATRPO-UCB with cubic displacement actions (0.5 = stay, fine near "
            "it, up to +-L/2), cubic weights (full excitation the broad top) and the C5 safety "
            "layer in training",
            learner=HATRPO,
            config_factory=lambda: HATRPOConfig(policy="beta"),
            overrides={"env": _DISPLACEMENT_ENV},
        ),
        AlgorithmSpec(
            name="hatrpo-ucb-pc",
            label="HATRPO-UCB-PC",
            description="ours, preference-conditioned: HATRPO-UCB-D trained over energy "
            "preferences E_ref x [0.25, 4] (log-uniform per task, observed), one policy for "
            "every energy weight",
            learner=HATRPO,
            config_factory=lambda: HATRPOConfig(policy="beta"),
            overrides={
                "env": {
                    **_DISPLACEMENT_ENV,
                    "preference": {"conditioned": True, "energy_scale_range": [0.25, 4.0]},
                }
            },
        ),
        AlgorithmSpec(
            name="hatrpo",
            label="HATRPO",
            description="conventional HATRPO: Gaussian policy, enhanced observation, EP state",
            learner=HATRPO,
            config_factory=lambda: HATRPOConfig(policy="gaussian"),
            overrides={"env": {"observation": "enhanced", "global_state": "ep"}},
        ),
        AlgorithmSpec(
            name="mappo",
            label="MAPPO",
            description="MAPPO (Yu et al. 2021): one shared Gaussian actor and critic with agent "
            "ids, EP-state critic",
            learner=PPO,
            config_factory=lambda: PPOConfig(parameter_sharing=True, critic_input="state"),
            overrides={"env": {"observation": "enhanced", "global_state": "ep"}},
        ),
        AlgorithmSpec(
            name="ippo",
            label="IPPO",
            description="IPPO (de Witt et al. 2020): per-agent Gaussian actors and local "
            "observation critics",
            learner=PPO,
            config_factory=lambda: PPOConfig(parameter_sharing=False, critic_input="observation"),
            overrides={"env": {"observation": "enhanced", "global_state": "ep"}},
        ),
        AlgorithmSpec(
            name="maddpg",
            label="MADDPG",
            description="MADDPG (Lowe et al. 2017): deterministic actors, centralised Q critics "
            "on all observations and actions, replay buffer",
            learner=MADDPG,
            config_factory=MADDPGConfig,
            overrides={"env": {"observation": "enhanced", "global_state": "ep"}},
        ),
        *(
            AlgorithmSpec(
                name=formation,
                label=formation.upper(),
                description=f"{formation.upper()} baseline: {shape} formation centred in the box, "
                "uniform excitation, slots by minimum energy, kept for later BSs",
                learner=FormationPolicy,
                config_factory=partial(FormationConfig, formation=formation),
                overrides={"env": {"observation": "enhanced", "global_state": "ep"}},
                trainable=False,
            )
            for formation, shape in (("laa", "linear"), ("raa", "rectangular (most square grid)"))
        ),
        AlgorithmSpec(
            name="stay",
            label="stay",
            description="stay baseline: every UAV keeps its start position, uniform excitation "
            "(zero flight energy)",
            learner=StayPolicy,
            config_factory=StayConfig,
            overrides={"env": {"observation": "enhanced", "global_state": "ep"}},
            trainable=False,
        ),
    ]
    return {spec.name: spec for spec in specs}


ALGORITHMS: dict[str, AlgorithmSpec] = _entries()
"""Every registered algorithm by name."""

PAPER_LEARNERS: tuple[str, ...] = ("maddpg", "ippo", "mappo", "hatrpo", "hatrpo-ucb")
"""The five learners of the paper's comparison (Sec. 5), its proposed method last."""

COMPARED_LEARNERS: tuple[str, ...] = (*PAPER_LEARNERS, "hatrpo-ucb-d")
"""The paper's five learners and ours (HATRPO-UCB-D), as the studies compare them."""


def label_of(name: str) -> str:
    """The display label of the registered algorithm ``name``."""
    return get_algorithm(name).label


def get_algorithm(name: str) -> AlgorithmSpec:
    """The registry entry ``name``; ``KeyError`` with the known names otherwise."""
    if name not in ALGORITHMS:
        raise KeyError(f"unknown algorithm {name!r}; known: {', '.join(sorted(ALGORITHMS))}")
    return ALGORITHMS[name]
