# The UVAA collaborative-beamforming game as a BenchMARL task (uavcb.integrations.benchmarl).
# The defaults live in UVAATaskConfig; this file repeats them for the hydra CLI:
#   python -m uavcb.integrations.benchmarl algorithm=mappo task=uavcb/uvaa task.num_uavs=8
defaults:
  - uavcb_uvaa_config
  - _self_

# number N of UAVs (agents) of the paper's scenario
num_uavs: 16
# local observation: enhanced (paper Eq. 10) or plain (Cartesian, ablation)
observation: enhanced
# kind of ("uav", "global_state"): agent_specific, ep or fp (BenchMARL's models read only the observation)
global_state: agent_specific
# compute the observation after the (terminal) step instead of zeros (about 1.4x slower)
terminal_observation: false
