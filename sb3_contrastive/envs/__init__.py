"""Goal-conditioned envs of the package, registered under the ``sb3_contrastive/`` namespace."""

from gymnasium.envs.registration import register, registry

from sb3_contrastive.envs.point_reach import PointReachEnv

# A string entry point, so that the spec serialises (Minari datasets store it).
if "sb3_contrastive/PointReach-v0" not in registry:
    register(
        "sb3_contrastive/PointReach-v0", entry_point="sb3_contrastive.envs.point_reach:PointReachEnv", max_episode_steps=50
    )

__all__ = ["PointReachEnv"]
