"""Offline training from local datasets (Minari, npz), the behaviour-cloning term, offline-to-online."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import RescaleAction, TimeLimit
from stable_baselines3.common.callbacks import EvalCallback

from sb3_contrastive import GCBC, ContrastiveRL
from sb3_contrastive.common.datasets import Episode, collect_episodes, load_episodes, save_episodes_minari, save_episodes_npz
from sb3_contrastive.common.evaluation import evaluate_success
from sb3_contrastive.crl import GCBC as GCBC_PRESET
from sb3_contrastive.envs import PointReachEnv
from tests.conftest import FAST, make_point_env

ENV_ID = "sb3_contrastive/PointReach-v0"


@pytest.fixture
def episodes() -> list[Episode]:
    return collect_episodes(make_point_env(), 6, seed=0)


def assert_same_episodes(a: list[Episode], b: list[Episode]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.actions, y.actions)
        for key in x.observations:
            np.testing.assert_array_equal(x.observations[key], y.observations[key])


def test_collected_episodes_have_one_more_state_than_actions(episodes):
    assert all(len(e.actions) == 20 and len(e.observations["observation"]) == 21 for e in episodes)
    # Consecutive states differ by at most one step of 0.1 per axis.
    steps = np.abs(np.diff(episodes[0].observations["observation"], axis=0))
    assert steps.max() <= 0.1 + 1e-6


def test_npz_round_trip(tmp_path, episodes):
    save_episodes_npz(tmp_path / "data.npz", episodes)
    assert_same_episodes(load_episodes(tmp_path / "data.npz"), episodes)


def test_minari_round_trip_with_minaris_writer_and_reader(tmp_path, monkeypatch, episodes):
    minari = pytest.importorskip("minari")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    save_episodes_minari("pointreach/random-v0", episodes, gym.make(ENV_ID), algorithm_name="random")
    assert_same_episodes(load_episodes("pointreach/random-v0"), episodes)
    dataset = minari.load_dataset("pointreach/random-v0")
    assert_same_episodes(load_episodes(dataset), episodes)
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST)
    model.load_dataset(dataset)
    assert model.replay_buffer.n_transitions == dataset.total_steps == 120


def test_dataset_actions_are_scaled_like_sb3_stores_them(episodes):
    env = RescaleAction(make_point_env(), -2.0, 2.0)
    doubled = [Episode(e.observations, 2.0 * e.actions) for e in episodes]
    model = ContrastiveRL("MultiInputPolicy", env, **FAST)
    model.load_dataset(doubled)
    batch = model.replay_buffer.sample(500)
    # Each stored action is the dataset's action at that state, scaled from the env's [-2, 2] to [-1, 1].
    taken = {tuple(o): a for e in doubled for o, a in zip(e.observations["observation"][:-1], e.actions, strict=True)}
    expected = np.stack([taken[tuple(o)] / 2.0 for o in batch.observations["observation"].numpy()])
    np.testing.assert_allclose(batch.actions.numpy(), expected, atol=1e-6)  # float32 rounding of the scaling
    assert np.abs(expected).max() > 0.9


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda e: Episode({k: v for k, v in e.observations.items() if k != "achieved_goal"}, e.actions), "lack the keys"),
        (lambda e: Episode({k: v[:-1] for k, v in e.observations.items()}, e.actions), "one observation more than actions"),
        (lambda e: Episode(e.observations, 3.0 * e.actions + 5.0), "outside the action space"),
        (lambda e: Episode(e.observations, e.actions[:, :1]), "actions have shape"),
    ],
)
def test_bad_datasets_are_clear_errors(episodes, change, message):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST)
    with pytest.raises((KeyError, ValueError), match=message):
        model.load_dataset([change(e) for e in episodes])


def test_unknown_dataset_file_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match=r"not a \.npz file"):
        load_episodes(tmp_path / "data.hdf5")


def test_learn_offline_needs_data():
    with pytest.raises(ValueError, match="load_dataset"):
        ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST).learn_offline(10)


def test_offline_without_env_then_online(tmp_path, episodes):
    """A saved zip, loaded with no env, trains offline; with an env, callbacks count gradient steps; then online."""
    ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST).save(tmp_path / "untrained")
    model = ContrastiveRL.load(tmp_path / "untrained")
    model.load_dataset(episodes)
    model.learn_offline(100, progress_bar=True, log_interval=50)
    assert model.num_timesteps == 100 and model._n_updates == 100 and model.env is None

    # SB3's callbacks need an env: the one to evaluate on.
    model.set_env(make_point_env())
    evaluation = EvalCallback(make_point_env(), eval_freq=50, n_eval_episodes=2, log_path=str(tmp_path))
    model.learn_offline(200, callback=evaluation)
    np.testing.assert_array_equal(np.load(tmp_path / "evaluations.npz")["timesteps"], [50, 100, 150, 200])

    before = model.replay_buffer.n_transitions
    model.learning_starts = 0
    model.learn(200)
    assert model.num_timesteps == 200 and model._n_updates > 300
    assert model.replay_buffer.n_transitions == before + 200


@pytest.mark.slow
def test_offline_contrastive_rl_beats_behaviour_cloning(tmp_path, monkeypatch):
    """
    Random-walk data from 50-step PointReach episodes; the test asks to reach goals within 20 steps.
    Goal-conditioned BC reproduces the data's pace (the mean random step towards a future state is
    slow), while offline CRL maximises the discounted chance of reaching the goal, so it moves at full speed.
    """
    pytest.importorskip("minari")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    save_episodes_minari("pointreach/random-v0", collect_episodes(gym.make(ENV_ID), 200, seed=0), gym.make(ENV_ID))
    success = {}
    # Table 3's choices (future goals for the actor, twin critics, repr_dim 16), at the online width for speed.
    crl = dict(bc_coef=0.05, policy_kwargs=dict(n_critics=2, repr_dim=16))
    for name, algorithm, settings in (("crl", ContrastiveRL, crl), ("bc", GCBC, {})):
        model = algorithm(
            "MultiInputPolicy", gym.make(ENV_ID), batch_size=256, random_goal_fraction=0.0, buffer_size=100_000, seed=0,
            device="cpu", **settings,
        )  # fmt: skip
        model.load_dataset("pointreach/random-v0")
        model.learn_offline(2_000)
        success[name] = evaluate_success(model, TimeLimit(PointReachEnv(), 20), n_eval_episodes=100)["success_any"]
    # Measured at 2,000 steps: CRL 0.92 / 0.91 and BC 0.44 / 0.44 (seeds 0 / 1); at 3,000, 0.96-0.99 vs 0.33-0.40.
    assert success["crl"] >= 0.75 and success["crl"] >= success["bc"] + 0.25, success


def _straight_line_episodes(n: int, seed: int, steps: int = 8) -> list[Episode]:
    """PointReach episodes at one constant action each: every future state lies along it from every state."""
    rng = np.random.default_rng(seed)
    episodes = []
    for _ in range(n):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        start = rng.uniform(-0.2, 0.2, 2).astype(np.float32)
        positions = start + 0.1 * np.arange(steps + 1, dtype=np.float32)[:, None] * action
        goal = np.repeat(positions[-1:], steps + 1, axis=0)
        observations = {"observation": positions, "achieved_goal": positions.copy(), "desired_goal": goal}
        episodes.append(Episode(observations, np.repeat(action[None], steps, axis=0)))
    return episodes


def test_gcbc_clones_the_action_that_leads_to_each_future_goal_with_no_critic():
    """GCBC's actor is the data's action given (s, future g): here the episode's one action."""
    settings = {**FAST, "policy_kwargs": {"net_arch": [32, 32]}, "batch_size": 128, "learning_rate": 1e-3}
    model = GCBC("MultiInputPolicy", make_point_env(), **settings, seed=0)

    def action_error() -> float:
        errors = []
        for episode in _straight_line_episodes(50, seed=1):
            # From the start towards the state 3 steps on, which only the episode's action reaches.
            start, goal = episode.observations["observation"][0], episode.observations["observation"][3]
            action, _ = model.predict({"observation": start, "achieved_goal": start, "desired_goal": goal}, deterministic=True)
            errors.append(np.abs(action - episode.actions[0]).max())
        return float(np.mean(errors))

    untrained = action_error()
    model.load_dataset(_straight_line_episodes(400, seed=0))
    model.learn_offline(1_500)
    # Measured: 0.68 untrained, 0.13 after 1,500 gradient steps (0.20 at lr 3e-4); the data's actions are uniform.
    assert untrained > 0.5 and action_error() < 0.2
    assert sorted(name for name, _ in model.policy.named_children()) == ["actor"]
    # The old way, the GCBC preset on ContrastiveRL, says what replaced it.
    with pytest.raises(ValueError, match=r"use sb3_contrastive\.GCBC"):
        ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, **GCBC_PRESET})
