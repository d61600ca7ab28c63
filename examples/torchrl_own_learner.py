"""Your own learner on the native TorchRL env: REINFORCE with a batch-mean baseline and one
linear Gaussian policy shared by the agents, on one-slot episodes (every task ends after its
step, so the return is the reward).

    python examples/torchrl_own_learner.py    # UAVCB_EXAMPLE_BUDGET=tiny: the test suite's size
"""

import os

import torch

from uavcb.env.torchrl import make_torchrl_env
from uavcb.scenario import Scenario

TINY = os.environ.get("UAVCB_EXAMPLE_BUDGET") == "tiny"
ITERATIONS, TASKS = (3, 64) if TINY else (200, 512)
STD = 0.1  # exploration noise of every action coordinate

torch.manual_seed(0)
env = make_torchrl_env(TASKS, seed=0, scenario=Scenario(num_uavs=4))
observation_size = env.observation_spec["uav", "observation"].shape[-1]
policy = torch.nn.Linear(observation_size, 4)  # mean of each action coordinate (pre-sigmoid)
optimiser = torch.optim.Adam(policy.parameters(), lr=1e-2)

for iteration in range(ITERATIONS):
    tensordict = env.reset()
    observation = tensordict["uav", "observation"]  # [B, N, O]
    mean = torch.sigmoid(policy(observation))  # [B, N, 4] in (0, 1)
    action = (mean + STD * torch.randn_like(mean)).clamp(0.0, 1.0).detach()
    tensordict["uav", "action"] = action
    reward = env.step(tensordict)["next", "uav", "reward"].squeeze(-1)  # [B, N]
    log_prob = torch.distributions.Normal(mean, STD).log_prob(action).sum(-1)  # [B, N]
    loss = -((reward - reward.mean()) * log_prob).mean()
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()
    if iteration == 0 or iteration == ITERATIONS - 1 or iteration % 50 == 0:
        print(f"iteration {iteration:4d}: mean reward per agent {reward.mean().item():9.4f}")
