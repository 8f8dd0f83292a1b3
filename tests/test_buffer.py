"""The episodic goal buffer: geometric future offsets, episode and env boundaries, ring overwrites, save/load."""

import numpy as np
import pytest
from gymnasium import spaces
from scipy import stats
from stable_baselines3.common.save_util import load_from_pkl, save_to_pkl

from sb3_contrastive import EpisodicGoalBuffer

# Each observation encodes (env index, episode index, time step), so a sample tells where it came from.
TAG = spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float32)
SPACE = spaces.Dict({"observation": TAG, "achieved_goal": TAG, "desired_goal": TAG})
ACTIONS = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)


def tagged(env_ids: np.ndarray, episodes: np.ndarray, steps: np.ndarray) -> dict[str, np.ndarray]:
    tag = np.stack([env_ids, episodes, steps], axis=1).astype(np.float32)
    return {"observation": tag, "achieved_goal": tag.copy(), "desired_goal": np.zeros_like(tag)}


def fill(buffer: EpisodicGoalBuffer, lengths: list[list[int]], n_steps: int) -> list[tuple[int, int]]:
    """
    Step ``n_envs`` fake envs whose episodes have the given lengths (cycled), as SB3's VecEnv would.

    :return: (env, episode) pairs whose episode finished
    """
    n_envs = buffer.n_envs
    episode, step, index = np.zeros(n_envs, int), np.zeros(n_envs, int), np.zeros(n_envs, int)
    finished = []
    env_ids = np.arange(n_envs)
    for _ in range(n_steps):
        obs = tagged(env_ids, episode, step)
        length = np.array([lengths[e][index[e] % len(lengths[e])] for e in range(n_envs)])
        done = step + 1 == length
        next_obs = tagged(env_ids, episode, step + 1)
        buffer.add(obs, next_obs, np.full((n_envs, 1), 0.5), np.zeros(n_envs), done, [{} for _ in range(n_envs)])
        for e in np.flatnonzero(done):
            finished.append((int(e), int(episode[e])))
        step = np.where(done, 0, step + 1)
        episode, index = episode + done, index + done
    return finished


def truncated_geometric(gamma: float, horizon: int) -> np.ndarray:
    weights = gamma ** np.arange(1, horizon + 1)
    return weights / weights.sum()


def test_offsets_follow_truncated_geometric_law():
    gamma, length = 0.9, 40
    buffer = EpisodicGoalBuffer(100_000, SPACE, ACTIONS, device="cpu", gamma=gamma)
    fill(buffer, [[length]], 20 * length)
    np.random.seed(0)
    batch = buffer.sample(200_000)
    steps = batch.observations["observation"][:, 2].numpy().astype(int)
    offsets = batch.goals[:, 2].numpy().astype(int) - steps

    # Pool the expected probability of every offset over the sampled start steps (each has its own truncation).
    expected = np.zeros(length + 1)
    for step, count in zip(*np.unique(steps, return_counts=True), strict=True):
        expected[1 : length - step + 1] += count * truncated_geometric(gamma, length - step)
    observed = np.bincount(offsets, minlength=length + 1)
    assert observed[0] == 0 and offsets.min() >= 1, "the goal must be a strictly future state"
    observed, expected = observed[1:], expected[1:]
    assert expected.min() > 5, "every bin is large enough for the chi-square approximation"
    assert stats.chisquare(observed, expected).pvalue > 1e-3

    # The test has power: the same counts reject a uniform choice among the future states.
    uniform = np.zeros(length + 1)
    for step, count in zip(*np.unique(steps, return_counts=True), strict=True):
        uniform[1 : length - step + 1] += count / (length - step)
    assert stats.chisquare(observed, uniform[1:]).pvalue < 1e-12


@pytest.mark.parametrize("gamma", [0.9, 0.99])
def test_next_state_mixture_proportions(gamma):
    """NCE + C-learning draws the next state with probability (1 - gamma) / (2 - gamma), else the geometric law."""
    length, fraction = 40, (1 - gamma) / (2 - gamma)
    buffer = EpisodicGoalBuffer(100_000, SPACE, ACTIONS, device="cpu", gamma=gamma)
    fill(buffer, [[length]], 20 * length)
    np.random.seed(1)
    batch = buffer.sample(200_000, next_state_fraction=fraction)
    steps = batch.observations["observation"][:, 2].numpy().astype(int)
    offsets = batch.goals[:, 2].numpy().astype(int) - steps
    expected = np.zeros(length + 1)
    for step, count in zip(*np.unique(steps, return_counts=True), strict=True):
        expected[1 : length - step + 1] += count * (1 - fraction) * truncated_geometric(gamma, length - step)
    expected[1] += fraction * len(steps)
    observed = np.bincount(offsets, minlength=length + 1)
    assert observed[0] == 0
    assert stats.chisquare(observed[1:], expected[1:]).pvalue > 1e-3
    # Power: the plain geometric law (no mixture) is rejected by the same counts.
    plain = np.zeros(length + 1)
    for step, count in zip(*np.unique(steps, return_counts=True), strict=True):
        plain[1 : length - step + 1] += count * truncated_geometric(gamma, length - step)
    assert stats.chisquare(observed[1:], plain[1:]).pvalue < 1e-12


def test_next_observations_are_the_following_row():
    buffer = EpisodicGoalBuffer(1_000, SPACE, ACTIONS, device="cpu", n_envs=2)
    fill(buffer, [[5, 3], [4]], 60)
    batch = buffer.sample(2_000, next_state_fraction=1.0, next_observations=True)
    obs, next_obs = batch.observations["observation"].numpy(), batch.next_observations["observation"].numpy()
    # Same env, same episode, one step later; and with next_state_fraction=1 the goal is that state.
    np.testing.assert_array_equal(next_obs[:, :2], obs[:, :2])
    np.testing.assert_array_equal(next_obs[:, 2], obs[:, 2] + 1)
    np.testing.assert_array_equal(batch.goals.numpy(), next_obs)
    assert buffer.sample(8).next_observations is None


def test_add_episode_stores_whole_episodes():
    buffer = EpisodicGoalBuffer(40, SPACE, ACTIONS, device="cpu", n_envs=2)
    for episode in range(12):
        length = 3 + episode % 4
        steps = np.arange(length + 1)
        tags = tagged(np.full(length + 1, episode % 2), np.full(length + 1, episode), steps)
        buffer.add_episode(tags, np.full((length, 1), 0.25), env_idx=episode % 2)
    # 20 rows per column: the oldest episodes were overwritten and dropped whole.
    batch = buffer.sample(5_000)
    obs, goals = batch.observations["observation"].numpy(), batch.goals.numpy()
    np.testing.assert_array_equal(goals[:, :2], obs[:, :2])
    assert (goals[:, 2] > obs[:, 2]).all() and np.all(batch.actions.numpy() == 0.25)
    kept = {int(e) for e in np.unique(obs[:, 1])}
    # Each column (episodes of one parity) keeps, of its 20 rows, the newest episodes that fit whole.
    expected = set()
    for column in (0, 1):
        rows = 0
        for episode in reversed(range(column, 12, 2)):
            rows += 3 + episode % 4 + 1
            if rows > 20:
                break
            expected.add(episode)
    assert kept == expected == {4, 6, 7, 8, 9, 10, 11}
    assert buffer.n_transitions == sum(3 + e % 4 for e in expected)


def test_start_states_are_uniform_over_transitions():
    buffer = EpisodicGoalBuffer(10_000, SPACE, ACTIONS, device="cpu", gamma=0.9)
    fill(buffer, [[10]], 500)
    np.random.seed(1)
    steps = buffer.sample(50_000).observations["observation"][:, 2].numpy().astype(int)
    counts = np.bincount(steps, minlength=10)
    assert len(counts) == 10, "the terminal state of an episode is never a start state"
    assert stats.chisquare(counts).pvalue > 1e-3


def test_grouped_batches_hold_whole_groups_of_uniform_transitions():
    buffer = EpisodicGoalBuffer(3_000, SPACE, ACTIONS, device="cpu", n_envs=2, gamma=0.9)
    # Episodes of 5 and 20 transitions in turn, over two envs; the ring wraps.
    fill(buffer, [[5, 20], [20, 5]], 2_000)
    np.random.seed(3)
    batches = [buffer.sample(64, transitions_per_episode=8) for _ in range(300)]
    for batch in batches[:20]:
        start = batch.observations["observation"].numpy()
        _, counts = np.unique(start[:, :2], axis=0, return_counts=True)
        assert (counts % 8 == 0).all(), "every episode drawn brings 8 of its transitions"
        assert len(counts) < 64 / 4 and (np.diff(start[:, 1]) != 0).mean() > 0.5, "few episodes, rows shuffled"
        np.testing.assert_array_equal(batch.goals.numpy()[:, :2], start[:, :2])
    # Each row is still a uniform draw of the buffer's transitions: 4/5 of them lie in the 20-transition episodes
    # (env 0's odd episodes, env 1's even ones), and within those every time step is as likely.
    start = np.concatenate([batch.observations["observation"].numpy() for batch in batches]).astype(int)
    long = (start[:, 0] + start[:, 1]) % 2 == 1
    assert abs(long.mean() - 0.8) < 0.02
    assert stats.chisquare(np.bincount(start[long, 2], minlength=20)).pvalue > 1e-3
    assert len(buffer.sample(50, transitions_per_episode=8).actions) == 50, "a last group cut to the batch size"


def test_goals_never_cross_episodes_or_envs():
    buffer = EpisodicGoalBuffer(6_000, SPACE, ACTIONS, device="cpu", n_envs=3, gamma=0.99)
    # Interleaved episodes of different lengths per env; the ring wraps several times.
    fill(buffer, [[7, 13, 2], [21, 5], [1, 30, 9]], 9_000)
    np.random.seed(2)
    batch = buffer.sample(50_000)
    start, goal = batch.observations["observation"].numpy(), batch.goals.numpy()
    np.testing.assert_array_equal(start[:, :2], goal[:, :2])
    assert (goal[:, 2] > start[:, 2]).all()
    assert set(np.unique(start[:, 0]).astype(int)) == {0, 1, 2}


def test_actions_are_those_taken_at_the_start_state():
    buffer = EpisodicGoalBuffer(1_000, SPACE, ACTIONS, device="cpu", n_envs=2)
    env_ids = np.arange(2)
    for step in range(5):
        obs = tagged(env_ids, np.zeros(2), np.full(2, step))
        action = (obs["observation"][:, :1] + 10 * step) / 100  # unique per (env, step)
        done = np.full(2, step == 4)
        buffer.add(obs, tagged(env_ids, np.zeros(2), np.full(2, step + 1)), action, np.zeros(2), done, [{}, {}])
    batch = buffer.sample(500)
    obs = batch.observations["observation"].numpy()
    np.testing.assert_allclose(batch.actions.numpy()[:, 0], (obs[:, 0] + 10 * obs[:, 2]) / 100, rtol=1e-6)
    # The terminal observation is stored once, as the last state of its episode, and serves as a goal.
    assert batch.goals[:, 2].max() == 5


def test_overwritten_episodes_are_dropped_whole():
    buffer = EpisodicGoalBuffer(50, SPACE, ACTIONS, device="cpu", gamma=0.99)
    # 10 rows per episode: episodes 5 and 6 overwrite episodes 0 and 1, and the unfinished episode 7
    # has overwritten the first 3 rows of episode 2.
    finished = fill(buffer, [[9]], 66)
    assert buffer.size() == 50
    np.random.seed(3)
    start = buffer.sample(5_000).observations["observation"].numpy()
    episodes = set(np.unique(start[:, 1]).astype(int))
    assert episodes == {3, 4, 5, 6}, f"only intact finished episodes are sampled, got {episodes}"
    assert buffer.n_transitions == 4 * 9
    assert len(finished) == 7


def test_no_finished_episode_is_a_clear_error():
    buffer = EpisodicGoalBuffer(100, SPACE, ACTIONS, device="cpu")
    fill(buffer, [[50]], 10)
    with pytest.raises(RuntimeError, match="no finished episode"):
        buffer.sample(4)


def test_nan_observation_is_refused_before_storing():
    buffer = EpisodicGoalBuffer(100, SPACE, ACTIONS, device="cpu")
    obs = tagged(np.zeros(1), np.zeros(1), np.zeros(1))
    obs["observation"][0, 1] = np.nan
    with pytest.raises(ValueError, match="NaN or inf in observation key 'observation'"):
        buffer.add(obs, obs, np.zeros((1, 1)), np.zeros(1), np.zeros(1, bool), [{}])
    assert buffer.size() == 0


def test_save_load_mid_episode_keeps_episodes_intact(tmp_path):
    buffer = EpisodicGoalBuffer(1_000, SPACE, ACTIONS, device="cpu", n_envs=2, gamma=0.9)
    fill(buffer, [[10], [7]], 25)  # both envs stop mid-episode
    save_to_pkl(tmp_path / "buffer.pkl", buffer)
    loaded = load_from_pkl(tmp_path / "buffer.pkl")
    for key in SPACE.spaces:
        np.testing.assert_array_equal(loaded.get_observations(key), buffer.get_observations(key))
    np.testing.assert_array_equal(loaded.episode_length, buffer.episode_length)

    loaded.truncate_last_trajectory()
    # env 0 had 5 states of episode 2, env 1 had 4 states of episode 3: both become sampleable, truncated.
    assert loaded.n_transitions == buffer.n_transitions + 4 + 3
    np.random.seed(4)
    batch = loaded.sample(20_000)
    start, goal = batch.observations["observation"].numpy(), batch.goals.numpy()
    np.testing.assert_array_equal(start[:, :2], goal[:, :2])
    last = {(0, 2): 4, (1, 3): 3}
    for (env, episode), last_state in last.items():
        rows = (start[:, 0] == env) & (start[:, 1] == episode)
        assert rows.any() and goal[rows, 2].max() == last_state and start[rows, 2].max() == last_state - 1

    # Steps after the truncation start a new episode: nothing of the old one is glued to them.
    env_ids = np.arange(2)
    for step in range(3):
        obs = tagged(env_ids, np.full(2, 99), np.full(2, step))
        loaded.add(
            obs,
            tagged(env_ids, np.full(2, 99), np.full(2, step + 1)),
            np.zeros((2, 1)),
            np.zeros(2),
            np.full(2, step == 2),
            [{}, {}],
        )
    batch = loaded.sample(20_000)
    start, goal = batch.observations["observation"].numpy(), batch.goals.numpy()
    np.testing.assert_array_equal(start[:, :2], goal[:, :2])


def test_continued_episode_after_load_without_truncation(tmp_path):
    buffer = EpisodicGoalBuffer(1_000, SPACE, ACTIONS, device="cpu", gamma=0.9)
    fill(buffer, [[10]], 15)
    save_to_pkl(tmp_path / "buffer.pkl", buffer)
    loaded = load_from_pkl(tmp_path / "buffer.pkl")
    for step in range(5, 10):  # the env goes on with episode 1, steps 5..9
        obs = tagged(np.zeros(1), np.ones(1), np.full(1, step))
        loaded.add(
            obs,
            tagged(np.zeros(1), np.ones(1), np.full(1, step + 1)),
            np.zeros((1, 1)),
            np.zeros(1),
            np.array([step == 9]),
            [{}],
        )
    assert loaded.n_transitions == 20
    start = loaded.sample(10_000).observations["observation"].numpy()
    assert set(np.unique(start[start[:, 1] == 1, 2]).astype(int)) == set(range(10))


def test_image_observations_stay_uint8():
    image = spaces.Box(0, 255, shape=(3, 8, 8), dtype=np.uint8)
    space = spaces.Dict({"observation": image, "achieved_goal": image, "desired_goal": image})
    buffer = EpisodicGoalBuffer(100, space, ACTIONS, device="cpu")
    assert buffer.observations["observation"].dtype == np.uint8
    frame = {key: np.full((1, 3, 8, 8), 7, np.uint8) for key in space.spaces}
    for step in range(3):
        buffer.add(frame, frame, np.zeros((1, 1)), np.zeros(1), np.array([step == 2]), [{}])
    batch = buffer.sample(4)
    assert batch.goals.dtype.is_floating_point is False and batch.observations["observation"].dtype == batch.goals.dtype
