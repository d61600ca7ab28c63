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
# frame of the enhanced observation's angles: bs (the paper's) or reference
observation_frame: bs
# what an action means: absolute (the paper's target, Eq. 11) or displacement
action_mode: absolute
# kind of ("uav", "global_state"): agent_specific, ep or fp (BenchMARL's models read only the observation)
global_state: agent_specific
# compute the observation after the (terminal) step instead of zeros (about 1.4x slower)
terminal_observation: false
# key=value overrides of the scenario (uavcb train --show-config lists them under scenario.),
# e.g. [channel.carrier_frequency_hz=915e6]
scenario_overrides: []
# key=value overrides of the env config (under env.), e.g. [reward.energy_scale=4.0]
env_overrides: []
