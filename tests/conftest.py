import os

# Before torch and MuJoCo are imported: offscreen rendering, and one thread per test process (pytest-xdist runs
# one worker per core; the subprocesses that tests start inherit both).
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest
import torch as th
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.utils import set_random_seed

from sb3_contrastive.envs import PointReachEnv

th.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Slow tests first, the rest in file order: handed out in this order, the workers end on short tests, together."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


@pytest.fixture(autouse=True)
def seed_each_test() -> None:
    """Start every test from the same random state (python, numpy, torch), whatever ran before it in its worker, so
    that a model built or a buffer sampled without a seed is the same in CI as when its file runs alone."""
    set_random_seed(0)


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
