"""rl-baselines3-zoo integration: ``python -m sb3_contrastive.zoo {train,enjoy,record_video} ...``."""

from sb3_contrastive.zoo.cli import main, register

__all__ = ["main", "register"]
