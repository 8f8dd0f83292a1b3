"""Image FetchReach / FetchPush: spaces, checkers, goal images, exact state restore, success rule, perturbations, runs."""

import gymnasium as gym
import gymnasium_robotics
import mujoco
import numpy as np
import pytest
import torch as th
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_contrastive.common.robustness as robustness
from sb3_contrastive import ContrastiveRL
from sb3_contrastive.common.evaluation import evaluate_success
from sb3_contrastive.common.robustness import evaluate_perturbations
from sb3_contrastive.envs.fetch_image import AWAY, PERTURBATIONS, FetchImageEnv
from sb3_contrastive.envs.mujoco_images import sparse_reward
from tests.goal_envs import TINY_KWARGS, random_policy_success

gym.register_envs(gymnasium_robotics)

IDS = {"reach": "sb3_contrastive/FetchReachImage-v0", "push": "sb3_contrastive/FetchPushImage-v0"}
STATE_IDS = {"reach": "FetchReach-v4", "push": "FetchPush-v4"}
TINY = dict(learning_starts=100, **TINY_KWARGS)


def changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mask of the pixels that differ between two images."""
    return np.any(a != b, axis=-1)


@pytest.mark.parametrize("task", list(IDS))
def test_spaces_checkers_and_time_limit(task):
    env = gym.make(IDS[task])
    assert env.spec.max_episode_steps == 50
    check_env(env.unwrapped)
    gym_check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    for key in ("observation", "achieved_goal", "desired_goal"):
        assert obs[key].shape == (64, 64, 3) and obs[key].dtype == np.uint8 and env.observation_space[key].contains(obs[key])
    np.testing.assert_array_equal(obs["observation"], obs["achieved_goal"])
    assert {"is_success", "achieved_position", "desired_position"} <= set(info)
    for step in range(50):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated and truncated == (step == 49)
    env.close()


@pytest.mark.parametrize("task", list(IDS))
def test_same_seed_same_images_and_the_state_envs_dynamics(task):
    envs = [gym.make(IDS[task]) for _ in range(2)]
    state_env = gym.make(STATE_IDS[task])
    runs = []
    for env in envs:
        env.action_space.seed(3)
        obs, info = env.reset(seed=5)
        runs.append([np.stack([obs["observation"], obs["desired_goal"]])])
        for _ in range(10):
            obs, *_ = env.step(env.action_space.sample())
            runs[-1].append(np.stack([obs["observation"], obs["desired_goal"]]))
    np.testing.assert_array_equal(np.stack(runs[0]), np.stack(runs[1]))
    # The image env starts where gymnasium-robotics starts, and moves as it does, bit for bit.
    state_obs, _ = state_env.reset(seed=5)
    env = envs[0].unwrapped
    obs, info = env.reset(seed=5)
    np.testing.assert_array_equal(info["desired_position"], state_obs["desired_goal"])
    np.testing.assert_array_equal(info["achieved_position"], state_obs["achieved_goal"])
    env.action_space.seed(0)
    for _ in range(10):
        action = env.action_space.sample()
        state_obs, _, _, _, state_info = state_env.step(action)
        _, _, _, _, info = env.step(action)
        np.testing.assert_array_equal(info["achieved_position"], state_obs["achieved_goal"])
        assert info["is_success"] == bool(state_info["is_success"])
    # Another seed, another goal.
    assert not np.array_equal(env.reset(seed=6)[0]["desired_goal"], runs[0][0][1])
    for env in envs:
        env.close()


@pytest.mark.parametrize("task", list(IDS))
def test_goal_image_shows_the_goal_and_leaves_the_state_unchanged(task):
    env = FetchImageEnv(task)
    obs, _ = env.reset(seed=3)
    state, image, xpos = env.get_state(), env.render_image(), env.data.xpos.copy()
    goal_image = env.render_goal()
    np.testing.assert_array_equal(goal_image, obs["desired_goal"])
    assert changed(goal_image, image).sum() > 100
    np.testing.assert_array_equal(env.get_state(), state)  # time, qpos, qvel, warm start, mocap, ...
    np.testing.assert_array_equal(env.data.xpos, xpos)
    np.testing.assert_array_equal(env.render_image(), image)
    # The goal image is the scene placed at the goal: for reach the gripper within 1 cm of it, for
    # push the block on it (then the state is put back).
    if task == "reach":
        env.move_gripper(env.goal_position)
        assert np.linalg.norm(env.gripper_position() - env.goal_position) < 0.01
    else:
        env._set_object_qpos(AWAY)
        mujoco.mj_forward(env.model, env.data)
        block_away = env.render_image()
        env.set_state(state)
        assert changed(block_away, image).sum() > 10, "the block is seen in the start image"
    env.close()


def _place_and_step(env: FetchImageEnv, position: np.ndarray) -> tuple[float, dict]:
    if env.task == "reach":
        env.move_gripper(position, tolerance=0.002)
    else:
        env._set_object_qpos(np.concatenate([position[:2], [env.fetch.height_offset], AWAY[3:]]))
        mujoco.mj_forward(env.model, env.data)
    _, reward, _, _, info = env.step(np.zeros(4, dtype=np.float32))
    return reward, info


@pytest.mark.parametrize("task", list(IDS))
def test_success_within_five_centimetres_on_hand_placed_states(task):
    env = FetchImageEnv(task)
    env.reset(seed=0)
    # A goal by hand, 14 cm from the initial gripper, on the table for push.
    goal = env.fetch.initial_gripper_xpos + np.array([0.1, 0.1, 0.05 if task == "reach" else 0.0])
    if task == "push":
        goal[2] = env.fetch.height_offset
    env.fetch.goal = goal
    reward, info = _place_and_step(env, goal)
    assert info["is_success"] and reward == 0.0 and np.linalg.norm(info["achieved_position"] - goal) < 0.01
    reward, info = _place_and_step(env, goal + np.array([0.06, 0.0, 0.0]))
    assert not info["is_success"] and reward == -1.0
    env.close()


@pytest.mark.parametrize("task", list(IDS))
def test_compute_reward_batch_equals_per_sample_through_wrappers(task):
    env = gym.make(IDS[task])
    env.action_space.seed(0)
    obs, info = env.reset(seed=1)
    achieved, desired, infos, rewards = [], [], [], []
    for _ in range(50):
        obs, reward, _, _, info = env.step(env.action_space.sample())
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        infos.append(info)
        rewards.append(reward)
    compute_reward = env.get_wrapper_attr("compute_reward")
    achieved, desired = np.stack(achieved), np.stack(desired)
    batch = compute_reward(achieved, desired, np.array(infos))
    assert batch.shape == (50,) and batch.dtype == np.float64
    np.testing.assert_array_equal(batch, compute_reward(achieved, desired, infos))
    np.testing.assert_array_equal(batch, [compute_reward(a, d, i) for a, d, i in zip(achieved, desired, infos, strict=True)])
    np.testing.assert_array_equal(batch, rewards)
    distances = np.linalg.norm([i["achieved_position"] - i["desired_position"] for i in infos], axis=-1)
    np.testing.assert_array_equal(batch, -(distances >= 0.05).astype(float))
    # Without infos (SB3's HER passes empty ones) and channels first (as SB3 stores images), the positions behind
    # the images the env returned give the same rewards.
    np.testing.assert_array_equal(compute_reward(achieved, desired, None), batch)
    first = achieved.transpose(0, 3, 1, 2), desired.transpose(0, 3, 1, 2)
    np.testing.assert_array_equal(compute_reward(*first, [{}] * 50), batch)
    # A relabelled goal, another image the env returned, is scored by the position behind it, not as the old goal.
    other, other_info = env.reset(seed=2)
    expected = sparse_reward(infos[0]["achieved_position"], other_info["desired_position"], 0.05)
    assert compute_reward(achieved[:1], other["desired_goal"][None], infos[:1]) == expected
    # An image that no env returned has no known position.
    with pytest.raises(ValueError, match="neither"):
        compute_reward(achieved[:1], 255 - other["desired_goal"][None], infos[:1])
    with pytest.raises(ValueError, match="one dict per pair"):
        compute_reward(achieved, desired, infos[:3])
    env.close()


def test_perturbations_change_the_scene_where_expected():
    original, default = FetchImageEnv("push", perturbation="original"), gym.make(IDS["push"])
    red, yellow = FetchImageEnv("push", perturbation="object_color"), gym.make(IDS["push"], perturbation="table_color")
    arm = FetchImageEnv("push", initial_arm_offset=PERTURBATIONS["arm_position"]["initial_arm_offset"])
    for seed in range(3):
        obs, info = original.reset(seed=seed)
        np.testing.assert_array_equal(default.reset(seed=seed)[0]["observation"], obs["observation"])
        np.testing.assert_array_equal(default.unwrapped.render_goal(), obs["desired_goal"])
        state = original.get_state()
        original._set_object_qpos(AWAY)
        mujoco.mj_forward(original.model, original.data)
        block = changed(original.render_image(), obs["observation"])
        original.set_state(state)
        # The object colour changes the block's pixels and only them.
        recoloured = changed(red.reset(seed=seed)[0]["observation"], obs["observation"])
        assert block.sum() > 10 and np.array_equal(recoloured, block)
        # The table colour changes much of the image (the table fills about half of it).
        assert changed(yellow.reset(seed=seed)[0]["observation"], obs["observation"]).mean() > 0.3
        # The arm starts moved by the offset (within 1 cm), at rest, with the same goal, the block 10 cm away.
        arm_obs, arm_info = arm.reset(seed=seed)
        offset = arm.gripper_position() - original.gripper_position()
        np.testing.assert_allclose(offset, arm.initial_arm_offset, atol=0.01)
        assert np.all(arm.data.qvel == 0.0) and changed(arm_obs["observation"], obs["observation"]).sum() > 50
        np.testing.assert_array_equal(arm_info["desired_position"], info["desired_position"])
        assert np.linalg.norm(arm.object_position()[:2] - arm.gripper_position()[:2]) >= 0.1
    with pytest.raises(ValueError, match="no object"):
        FetchImageEnv("reach", perturbation="object_color")
    reach = FetchImageEnv("reach", perturbation="arm_position")
    reach.reset(seed=0)
    expected = reach.fetch.initial_gripper_xpos + reach.initial_arm_offset
    np.testing.assert_allclose(reach.gripper_position(), expected, atol=0.01)
    for env in (original, default, red, yellow, arm, reach):
        env.close()


@pytest.mark.slow
@pytest.mark.parametrize("task", list(IDS))
def test_random_policy_success_rate(task):
    """Recorded in docs/guide/tasks.md (over 200 episodes there; 20 here)."""
    any_step, final = random_policy_success(IDS[task], 20)
    assert any_step < 0.5 and final < 0.5


@pytest.mark.slow
@pytest.mark.parametrize("task", list(IDS))
def test_contrastive_rl_runs_on_fetch_images(task):
    env = gym.make(IDS[task])
    model = ContrastiveRL("MultiInputPolicy", env, **TINY)
    model.learn(200)
    assert model._n_updates > 0 and model.replay_buffer.get_observations("desired_goal").dtype == np.uint8
    assert type(model.critic.psi_extractor.extractors["desired_goal"]).__name__ == "NatureCNN"
    env.close()


def test_perturbation_figures_aggregate_the_seeded_repeats():
    """Each variant's mean and std are over repeats whose env is seeded seed + repeat (stochastic actions, seeded)."""
    # Seeded weights: with whatever weights the test order leaves, the untrained policy can miss in every repeat.
    model = ContrastiveRL("MultiInputPolicy", gym.make(IDS["reach"]), seed=0, **TINY)
    th.manual_seed(0)
    original = {"original": {}}
    results = evaluate_perturbations(model, IDS["reach"], original, n_eval_episodes=4, n_repeats=3, deterministic=False)
    th.manual_seed(0)
    any_step, final = [], []
    for repeat in range(3):
        env = DummyVecEnv([lambda: Monitor(gym.make(IDS["reach"]))])
        env.seed(repeat)
        success = evaluate_success(model, env, n_eval_episodes=4, deterministic=False)
        any_step.append(success["success_any"])
        final.append(success["success_final"])
    assert np.std(any_step) > 0, "the repeats differ: a wrong mean or std would show"
    expected = {
        "success_any_mean": np.mean(any_step),
        "success_any_std": np.std(any_step),
        "success_final_mean": np.mean(final),
        "success_final_std": np.std(final),
    }
    assert results["original"] == pytest.approx(expected)


def test_evaluate_perturbations(monkeypatch):
    made, real_make = [], gym.make

    def make(env_id, **kwargs):
        env = real_make(env_id, **kwargs)
        made.append(env)
        return env

    model = ContrastiveRL("MultiInputPolicy", gym.make(IDS["push"]), **TINY)
    monkeypatch.setattr(robustness.gym, "make", make)
    variants = {"original": {}, "red": {"object_rgba": (1.0, 0.0, 0.0, 1.0)}}
    results = evaluate_perturbations(model, IDS["push"], variants, n_eval_episodes=1, n_repeats=2)
    assert set(results) == set(variants)
    for result in results.values():
        assert set(result) == {"success_any_mean", "success_any_std", "success_final_mean", "success_final_std"}
    assert made[0].unwrapped.object_rgba is None
    np.testing.assert_array_equal(made[1].unwrapped.object_rgba, [1.0, 0.0, 0.0, 1.0])
    assert made[1].unwrapped.model.mat_rgba[made[1].unwrapped.model.geom("object0").matid[0]][1] == 0.0
    assert set(robustness.default_perturbations(IDS["reach"])) == {"original", "table_color", "arm_position"}
