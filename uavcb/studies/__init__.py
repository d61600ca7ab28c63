"""The registry of studies: every figure and table of the paper, and the studies beyond it.

``uavcb reproduce <study>|all`` and ``uavcb reproduce --list`` are generated from
:data:`STUDIES`; a new study is one module exporting a :class:`~uavcb.experiments.study.Study`
plus one line below. The runner (:mod:`uavcb.experiments.runner`) trains their grids and runs
them.
"""

from __future__ import annotations

from typing import Any

from uavcb.experiments.study import Study
from uavcb.studies.ablation import ABLATION
from uavcb.studies.convergence import CONVERGENCE, ENERGY
from uavcb.studies.generalisation import GENERALISATION
from uavcb.studies.geometry_map import GEOMETRY_MAP
from uavcb.studies.hyperparameters import HYPERPARAMETERS
from uavcb.studies.optimality_gap import OPTIMALITY_GAP
from uavcb.studies.patterns import PATTERNS
from uavcb.studies.phase_error import PHASE_ERROR
from uavcb.studies.physics_figures import ENERGY_SPEED, RATE_DISTANCE
from uavcb.studies.position_error import POSITION_ERROR
from uavcb.studies.reward_scale import REWARD_SCALE
from uavcb.studies.scaling import SCALING
from uavcb.studies.sync_energy import SYNC_ENERGY
from uavcb.studies.table3 import TABLE3
from uavcb.studies.trade_off import TRADE_OFF
from uavcb.studies.versus_stay import VERSUS_STAY

__all__ = ["STUDIES"]

STUDIES: dict[str, Study[Any, Any]] = {
    study.name: study
    for study in (
        ENERGY_SPEED,  # paper Fig. 2
        RATE_DISTANCE,  # paper Fig. 3
        CONVERGENCE,  # paper Fig. 5
        ENERGY,  # paper Fig. 6
        TABLE3,  # paper Table III
        ABLATION,  # paper Fig. 7-8
        HYPERPARAMETERS,  # paper Fig. 9
        PHASE_ERROR,  # paper Fig. 10
        SYNC_ENERGY,  # paper Fig. 11
        PATTERNS,  # beam patterns of the mission formations
        OPTIMALITY_GAP,  # beyond the paper: per-task optimisation
        POSITION_ERROR,  # beyond the paper: hover position errors
        REWARD_SCALE,  # beyond the paper: the reward's unstated scales
        SCALING,  # beyond the paper: cost and outcome vs N
        GENERALISATION,  # beyond the paper: unseen BS distances and azimuths
        VERSUS_STAY,  # beyond the paper: learners against doing nothing
        TRADE_OFF,  # beyond the paper: the rate-energy trade-off for every preference
        GEOMETRY_MAP,  # beyond the paper: where geometry pays (band x hover error x N)
    )
}
"""Every registered study by name, in the paper's order."""
