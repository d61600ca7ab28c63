"""Actor and critic networks with per-agent weights stacked, and their distribution heads."""

from uavcb.policies.actor import AgentLinearisation, StackedActor
from uavcb.policies.critic import StackedCritic
from uavcb.policies.heads import HEADS, BetaHead, DistributionHead, GaussianHead, make_head
from uavcb.policies.sampling import sample_beta, sample_gamma
from uavcb.policies.stacked import StackedLinear, StackedMLP, StackedModule, agent_rows

__all__ = [
    "AgentLinearisation",
    "HEADS",
    "BetaHead",
    "DistributionHead",
    "GaussianHead",
    "StackedActor",
    "StackedCritic",
    "StackedLinear",
    "StackedMLP",
    "StackedModule",
    "agent_rows",
    "make_head",
    "sample_beta",
    "sample_gamma",
]
