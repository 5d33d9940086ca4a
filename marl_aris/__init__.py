"""marl_aris: multi-agent RL for aerial-RIS-assisted CoMP-NOMA networks."""

__version__ = "0.1.0"
