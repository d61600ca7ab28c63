"""The UVAA Markov game: a batched torch environment and its PettingZoo adapter.

The native TorchRL env, :mod:`uavcb.env.torchrl`, is imported on its own (extra ``[torchrl]``).
"""

from uavcb.env.core import ACTION_DIM, EnvConfig, Observation, StepResult, Task, UVAAEnv
from uavcb.env.features import RewardConfig
from uavcb.env.missions import MISSIONS, PAPER_MISSION, Mission, run_mission
from uavcb.env.pettingzoo import parallel_env

__all__ = [
    "ACTION_DIM",
    "MISSIONS",
    "PAPER_MISSION",
    "EnvConfig",
    "Mission",
    "Observation",
    "RewardConfig",
    "StepResult",
    "Task",
    "UVAAEnv",
    "parallel_env",
    "run_mission",
]
