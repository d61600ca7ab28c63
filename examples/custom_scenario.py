"""A custom scenario: 8 UAVs at 5.8 GHz with BSs 2-5 km away. Stay, the LAA formation and the
global per-task reference decide on the same seeded tasks; each decision is flown through the
C5 safety layer and scored with the same reward.

    python examples/custom_scenario.py        # UAVCB_EXAMPLE_BUDGET=tiny: the test suite's size
"""

import os
from dataclasses import replace

from uavcb.evaluate import deploy
from uavcb.experiments.tasks import study_task_set
from uavcb.optimise import TINY_GLOBAL_SEARCH, BatchObjective, global_search
from uavcb.runs import load_policy
from uavcb.scenario import ChannelParams, Scenario

TINY = os.environ.get("UAVCB_EXAMPLE_BUDGET") == "tiny"

scenario = Scenario(
    num_uavs=8,
    bs_distance_range_m=(2000.0, 5000.0),
    channel=ChannelParams(carrier_frequency_hz=5.8e9),
)
tasks = study_task_set(scenario, tasks=2 if TINY else 16, seed=0)  # positions [T, N, 3] ...

print(f"{'method':<8} {'reward/agent':>13} {'rate Mbit/s':>12} {'energy J':>10}")
for name in ("stay", "laa"):
    step = deploy(load_policy(name, scenario=scenario), tasks).step
    reward = step.reward.mean().item()  # [T, N] per-agent reward
    rate, energy = step.info["rate_bps"].mean().item(), step.info["total_energy_j"].mean().item()
    print(f"{name:<8} {reward:>13.4f} {rate / 1e6:>12.3f} {energy:>10.1f}")

# The reference: the best feasible decision a multi-start search finds on each task.
search = TINY_GLOBAL_SEARCH if TINY else replace(TINY_GLOBAL_SEARCH, budget=20_000)
results = global_search(BatchObjective(tasks, scenario), search)
reward = sum(r.reward for r in results) / len(results)
rate = sum(r.rate_bps for r in results) / len(results)
energy = sum(r.total_energy_j for r in results) / len(results)
print(f"{'global':<8} {reward:>13.4f} {rate / 1e6:>12.3f} {energy:>10.1f}")
