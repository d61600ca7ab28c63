"""uavcb: UAV-enabled collaborative beamforming with multi-agent deep reinforcement learning."""

__version__ = "0.2.0"
