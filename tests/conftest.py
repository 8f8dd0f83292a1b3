import os

import pytest
from gymnasium.wrappers import TimeLimit

from sb3_contrastive.envs import PointReachEnv

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering, before any MuJoCo import

# Small, fast settings shared by the behaviour tests (the defaults are the paper's, sized for 1M steps).
FAST = dict(
    learning_starts=100,
    buffer_size=5_000,
    batch_size=32,
    train_freq=8,
    gradient_steps=2,
    policy_kwargs=dict(net_arch=[32, 32], repr_dim=8),
    device="cpu",
)


def make_point_env() -> TimeLimit:
    return TimeLimit(PointReachEnv(), max_episode_steps=20)


@pytest.fixture
def point_env() -> TimeLimit:
    return make_point_env()
