"""The buffer's lean layout (float32 keys, an achieved goal read from the observation, desired goals once per
run) samples exactly what the plain layout samples, and takes the memory it says."""

import pickle

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_contrastive import EpisodicGoalBuffer

ACTIONS = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
PLAIN = dict(float_dtype=None, achieved_goal_source=None, goal_per_episode=False)
IMAGE = spaces.Box(0, 255, shape=(4, 4, 3), dtype=np.uint8)
IMAGE_SPACE = spaces.Dict({"observation": IMAGE, "achieved_goal": IMAGE, "desired_goal": IMAGE})
STATE = spaces.Box(-np.inf, np.inf, shape=(5,), dtype=np.float64)
GOAL = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float64)
STATE_SPACE = spaces.Dict({"observation": STATE, "achieved_goal": GOAL, "desired_goal": GOAL})


class GoalEnvs:
    """
    ``n_envs`` envs with random episode lengths (some end early, as by ``terminated``) and random states.

    :param space: ``IMAGE_SPACE`` (the achieved goal is the observation) or ``STATE_SPACE`` (the first two
        entries of the state)
    :param moving_goal: Whether env 1's desired goal moves at every step (a wrapper that moves goals)
    :param split_step: Global step from which the achieved goal no longer equals the observation
    """

    def __init__(self, space: spaces.Dict, n_envs: int = 3, moving_goal: bool = False, split_step: int | None = None):
        self.space, self.n_envs, self.moving_goal, self.split_step = space, n_envs, moving_goal, split_step
        self.rng = np.random.default_rng(0)
        self.t = 0
        self.steps = np.zeros(n_envs, dtype=int)
        self.lengths = self.rng.integers(2, 12, n_envs)
        self.goals = self._draw("desired_goal", n_envs)

    def _draw(self, key: str, n: int) -> np.ndarray:
        space = self.space[key]
        if space.dtype == np.uint8:
            return self.rng.integers(0, 256, (n, *space.shape), dtype=np.uint8)
        return self.rng.normal(size=(n, *space.shape))

    def observe(self) -> dict[str, np.ndarray]:
        state = self._draw("observation", self.n_envs)
        achieved = state.copy() if self.space["achieved_goal"].shape == state.shape[1:] else state[:, :2].copy()
        if self.split_step is not None and self.t >= self.split_step:
            achieved = self._draw("achieved_goal", self.n_envs)
        if self.moving_goal:
            self.goals[1] = self._draw("desired_goal", 1)[0]
        return {"observation": state, "achieved_goal": achieved, "desired_goal": self.goals.copy()}

    def step(self, buffers: list[EpisodicGoalBuffer], obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Add one step of every env to every buffer; return the next observations (after resets)."""
        self.t += 1
        self.steps += 1
        done = self.steps >= self.lengths
        next_obs = self.observe()
        action = self.rng.uniform(-1, 1, (self.n_envs, 2)).astype(np.float32)
        for buffer in buffers:
            buffer.add(obs, next_obs, action, np.zeros(self.n_envs), done, [{} for _ in range(self.n_envs)])
        for env in np.flatnonzero(done):
            self.steps[env], self.lengths[env] = 0, self.rng.integers(2, 12)
            self.goals[env] = self._draw("desired_goal", 1)[0]
        return self.observe() if done.any() else next_obs

    def run(self, buffers: list[EpisodicGoalBuffer], n_steps: int, obs: dict[str, np.ndarray] | None = None) -> dict:
        obs = self.observe() if obs is None else obs
        for _ in range(n_steps):
            obs = self.step(buffers, obs)
        return obs


def assert_same_samples(lean: EpisodicGoalBuffer, plain: EpisodicGoalBuffer, seed: int) -> None:
    for next_state_fraction, next_observations in [(0.0, False), (0.3, True)]:
        batches = []
        for buffer in (lean, plain):
            np.random.seed(seed)
            batches.append(buffer.sample(512, next_state_fraction=next_state_fraction, next_observations=next_observations))
        a, b = batches
        assert th.equal(a.actions, b.actions) and th.equal(a.goals, b.goals) and a.goals.dtype == b.goals.dtype
        for key in plain.observation_space.spaces:
            assert th.equal(a.observations[key], b.observations[key]), key
            if next_observations:
                assert th.equal(a.next_observations[key], b.next_observations[key]), key


@pytest.mark.parametrize(
    "space, moving_goal",
    [(IMAGE_SPACE, False), (STATE_SPACE, False), (STATE_SPACE, True)],
    ids=["image", "state", "state-moving-goal"],
)
def test_lean_layout_samples_exactly_as_the_plain_one(space, moving_goal):
    envs = GoalEnvs(space, moving_goal=moving_goal)
    # 30 rows per env: the ring wraps many times over 600 steps.
    lean = EpisodicGoalBuffer(90, space, ACTIONS, device="cpu", n_envs=3)
    plain = EpisodicGoalBuffer(90, space, ACTIONS, device="cpu", n_envs=3, **PLAIN)
    obs = envs.run([lean, plain], 300)
    assert_same_samples(lean, plain, seed=0)

    # A pickle round trip in the middle of the episodes, then the envs go on.
    lean, plain = pickle.loads(pickle.dumps(lean)), pickle.loads(pickle.dumps(plain))
    assert lean.current_states.any(), "the round trip happens mid-episode"
    envs.run([lean, plain], 300, obs)
    assert_same_samples(lean, plain, seed=1)
    for key in space.spaces:
        stored = lean.get_observations(key)
        np.testing.assert_array_equal(stored, plain.get_observations(key).astype(stored.dtype))

    # The lean layout stores less: no achieved-goal copy of an image, fewer goals than rows, float32 states.
    assert (space is IMAGE_SPACE) == ("achieved_goal" not in lean.observations)
    if not moving_goal:
        assert len(lean.goal_pool) < lean.buffer_size * lean.n_envs
    if space is STATE_SPACE:
        assert lean.observations["observation"].dtype == np.float32 and plain.observations["observation"].dtype == np.float64


def test_achieved_goal_that_stops_equalling_the_observation_is_stored_from_then_on():
    envs = GoalEnvs(IMAGE_SPACE, split_step=40)
    lean = EpisodicGoalBuffer(300, IMAGE_SPACE, ACTIONS, device="cpu", n_envs=3)
    plain = EpisodicGoalBuffer(300, IMAGE_SPACE, ACTIONS, device="cpu", n_envs=3, **PLAIN)
    obs = envs.run([lean, plain], 39)
    assert lean.achieved_goal_source == "observation" and "achieved_goal" not in lean.observations
    with pytest.warns(UserWarning, match="no longer equals observation key 'observation'"):
        envs.run([lean, plain], 60, obs)
    assert lean.achieved_goal_source is None
    np.testing.assert_array_equal(lean.observations["achieved_goal"], plain.observations["achieved_goal"])
    assert_same_samples(lean, plain, seed=2)


def test_declared_achieved_goal_source():
    lean = EpisodicGoalBuffer(90, IMAGE_SPACE, ACTIONS, device="cpu", n_envs=3, achieved_goal_source="observation")
    plain = EpisodicGoalBuffer(90, IMAGE_SPACE, ACTIONS, device="cpu", n_envs=3, **PLAIN)
    assert "achieved_goal" not in lean.observations
    GoalEnvs(IMAGE_SPACE).run([lean, plain], 100)
    assert_same_samples(lean, plain, seed=3)
    with pytest.raises(ValueError, match="shapes or dtypes differ"):
        EpisodicGoalBuffer(90, STATE_SPACE, ACTIONS, device="cpu", achieved_goal_source="observation")
    with pytest.raises(KeyError, match="must be another observation key stored at every row"):
        EpisodicGoalBuffer(90, IMAGE_SPACE, ACTIONS, device="cpu", achieved_goal_source="desired_goal")


def test_add_episode_goal_runs():
    """Offline episodes: a goal that moves mid-episode is kept per step; a constant goal takes one slot."""
    lean = EpisodicGoalBuffer(200, STATE_SPACE, ACTIONS, device="cpu")
    plain = EpisodicGoalBuffer(200, STATE_SPACE, ACTIONS, device="cpu", **PLAIN)
    rng = np.random.default_rng(1)
    for episode in range(30):
        n = int(rng.integers(3, 15))
        goals = np.repeat(rng.normal(size=(1, 2)), n + 1, axis=0)
        if episode % 3 == 0:  # the goal moves twice within the episode
            goals[n // 3 :] += 1.0
            goals[2 * n // 3 :] += 1.0
        state = rng.normal(size=(n + 1, 5))
        observations = {"observation": state, "achieved_goal": state[:, :2].copy(), "desired_goal": goals}
        actions = rng.uniform(-1, 1, (n, 2))
        for buffer in (lean, plain):
            buffer.add_episode(observations, actions)
        rows = (lean.column_pos[0] - n - 1 + np.arange(n + 1)) % lean.buffer_size
        assert len(np.unique(lean.goal_slot[rows, 0])) == (3 if episode % 3 == 0 else 1)
    assert_same_samples(lean, plain, seed=4)


def test_goal_pool_stays_bounded_by_the_live_episodes():
    envs = GoalEnvs(STATE_SPACE, n_envs=2)
    lean = EpisodicGoalBuffer(200, STATE_SPACE, ACTIONS, device="cpu", n_envs=2)
    plain = EpisodicGoalBuffer(200, STATE_SPACE, ACTIONS, device="cpu", n_envs=2, **PLAIN)
    # 100 rows per env hold at most 50 episodes (2+ rows each); 20,000 steps write ~3,000 episodes.
    envs.run([lean, plain], 20_000)
    assert len(lean.goal_pool) <= 2 * 100 + 64
    assert_same_samples(lean, plain, seed=5)


def test_buffer_pickled_before_the_lean_layout_loads():
    plain = EpisodicGoalBuffer(90, STATE_SPACE, ACTIONS, device="cpu", n_envs=3, **PLAIN)
    envs = GoalEnvs(STATE_SPACE)
    obs = envs.run([plain], 100)
    # The attributes of a buffer pickled by the previous version: no layout options, every key per row.
    state = {
        key: value
        for key, value in pickle.loads(pickle.dumps(vars(plain))).items()
        if key not in ("float_dtype", "goal_per_episode", "_find_source", "achieved_goal_source", "goal_pool", "goal_slot")
    }
    old = EpisodicGoalBuffer.__new__(EpisodicGoalBuffer)
    old.__setstate__(state)
    envs.run([old, plain], 100, obs)
    assert_same_samples(old, plain, seed=6)


def test_nbytes_per_layout():
    lean = EpisodicGoalBuffer(1_000, IMAGE_SPACE, ACTIONS, device="cpu")
    plain = EpisodicGoalBuffer(1_000, IMAGE_SPACE, ACTIONS, device="cpu", **PLAIN)
    GoalEnvs(IMAGE_SPACE, n_envs=1).run([lean, plain], 10)
    # Per row: the 48-byte image(s), two float32 actions, the episode's start and length (and the goal slot).
    assert plain.nbytes == 1_000 * (3 * 48 + 8 + 4 + 4)
    assert lean.nbytes == 1_000 * (48 + 8 + 4 + 4 + 4) + 64 * 48  # and a pool of 64 goals


def test_a_buffer_pickles_the_rows_it_has_written_until_it_wraps():
    envs = GoalEnvs(IMAGE_SPACE)
    buffer, twin = (EpisodicGoalBuffer(3_000, IMAGE_SPACE, ACTIONS, device="cpu", n_envs=3) for _ in range(2))
    obs = envs.run([buffer, twin], 100)
    pickled = pickle.dumps(buffer)
    # 100 of each env's 1,000 rows are written: the pickle holds about a tenth of the arrays.
    assert len(pickled) < buffer.nbytes / 5
    buffer = pickle.loads(pickled)
    assert buffer.observations["observation"].shape == twin.observations["observation"].shape
    assert buffer.actions.shape == twin.actions.shape and buffer.goal_slot.shape == twin.goal_slot.shape
    # Both go on alike, past the ring's wrap; a wrapped buffer pickles every row.
    obs = envs.run([buffer, twin], 1_200, obs)
    assert buffer.column_full.all()
    assert_same_samples(buffer, twin, seed=7)
    assert len(pickle.dumps(buffer)) > buffer.nbytes
    buffer = pickle.loads(pickle.dumps(buffer))
    for name in ("actions", "episode_start", "episode_length", "goal_slot"):
        np.testing.assert_array_equal(getattr(buffer, name), getattr(twin, name))
    envs.run([buffer, twin], 50, obs)
    assert_same_samples(buffer, twin, seed=8)
