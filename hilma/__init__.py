"""hilma: HiLMa-Res (hierarchical residual RL for quadruped loco-manipulation) as declarative experiments."""

__version__ = "0.1.0"
