"""The paper's sawyer tasks on Meta-World v3 (push, bin), state and image: spaces, goals, success rule, images, runs."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_contrastive import ContrastiveRL
from sb3_contrastive.envs import ENVS
from sb3_contrastive.envs.mujoco_images import goal_info, sparse_reward
from sb3_contrastive.envs.sawyer import SawyerGoalEnv
from tests.goal_envs import TINY_KWARGS, random_policy_success, seeded_rollout

# The goal-dimension ids (appendix F.2) are SawyerPushStateGoal-v0 cut short: tests/test_state_goals.py has them.
SAWYER_IDS = [env_id for env_id in ENVS if "Sawyer" in env_id and "GoalDims" not in env_id]
TASKS = ["push", "bin"]


@pytest.mark.parametrize("env_id", SAWYER_IDS)
def test_spaces_checkers_and_time_limit(env_id):
    env = gym.make(env_id)
    assert env.spec.max_episode_steps == 150
    check_env(env.unwrapped)
    gym_check_env(env.unwrapped, skip_render_check=False)
    obs, info = env.reset(seed=0)
    image, goal_dim = env.unwrapped.image, 7 if env.unwrapped.goal == "state" else 3
    shapes = {"observation": (11,), "achieved_goal": (goal_dim,), "desired_goal": (goal_dim,)}
    for key, shape in shapes.items():
        assert obs[key].shape == ((64, 64, 3) if image else shape) and obs[key].dtype == (np.uint8 if image else np.float64)
        assert env.observation_space[key].contains(obs[key])
    assert {"is_success", "achieved_position", "desired_position"} <= set(info)
    if not image:  # observation: hand xyz, gripper opening, object xyz, object quaternion
        np.testing.assert_array_equal(obs["achieved_goal"][-3:], obs["observation"][4:7])
        np.testing.assert_array_equal(obs["achieved_goal"][-3:], info["achieved_position"])
        np.testing.assert_array_equal(obs["desired_goal"][-3:], info["desired_position"])
    # compute_reward through the wrappers, as HER-style code and SB3's vec envs call it.
    reward = env.get_wrapper_attr("compute_reward")(obs["achieved_goal"], obs["desired_goal"], info)
    vec_env = DummyVecEnv([lambda: Monitor(gym.make(env_id))])
    assert vec_env.env_method("compute_reward", obs["achieved_goal"], obs["desired_goal"], info)[0] == reward
    assert isinstance(reward, np.float64) and reward == float(info["is_success"]) - 1.0


@pytest.mark.parametrize("task", TASKS)
def test_same_seed_same_episode_and_other_seeds_other_goals(task):
    env_id = "sb3_contrastive/SawyerPush-v0" if task == "push" else "sb3_contrastive/SawyerBin-v0"
    runs = [seeded_rollout(env_id, seed=5, action_seed=3, n_steps=10, keys=("observation", "desired_goal")) for _ in range(2)]
    np.testing.assert_array_equal(runs[0], runs[1])
    env = gym.make(env_id)
    goals = [env.reset(seed=seed)[0]["desired_goal"] for seed in range(5)]
    assert len({tuple(goal) for goal in goals}) == 5


def test_push_goals_in_the_papers_range():
    env = SawyerGoalEnv("push")
    goals, starts = [], []
    for seed in range(100):
        obs, _ = env.reset(seed=seed)
        goals.append(obs["desired_goal"])
        starts.append(obs["achieved_goal"])
    goals, starts = np.array(goals), np.array(starts)
    assert np.all((-0.1 <= goals[:, 0]) & (goals[:, 0] <= 0.1) & (0.5 <= goals[:, 1]) & (goals[:, 1] <= 0.9))
    assert goals[:, 0].max() - goals[:, 0].min() > 0.15 and goals[:, 1].max() - goals[:, 1].min() > 0.3  # spread
    # Meta-World's rule: never closer than 0.15 m to the puck; the goal's height is the resting puck's.
    assert np.all(np.linalg.norm(goals[:, :2] - starts[:, :2], axis=-1) >= 0.15)
    np.testing.assert_array_equal(goals[:, 2], starts[:, 2])
    assert np.all((-0.1 <= starts[:, 0]) & (starts[:, 0] <= 0.1) & (0.6 <= starts[:, 1]) & (starts[:, 1] <= 0.7))


def test_bin_goals_on_the_segment_from_the_cube_to_the_target_bin():
    env = SawyerGoalEnv("bin")
    target_xy = env.data.body("bin_goal").xpos[:2].copy()
    fractions = []
    for seed in range(100):
        obs, _ = env.reset(seed=seed)
        start, goal = obs["achieved_goal"], obs["desired_goal"]
        target = np.array([*target_xy, start[2]])
        fraction = np.dot(goal - start, target - start) / np.dot(target - start, target - start)
        np.testing.assert_allclose(goal, start + fraction * (target - start), atol=1e-12)
        fractions.append(fraction)
    assert 0.0 <= min(fractions) < 0.1 and 0.9 < max(fractions) <= 1.0


def test_air_bin_goals_as_the_paper_code_draws_them():
    env = SawyerGoalEnv("bin", bin_goals="air")
    centre = env.data.body("bin_goal").xpos[:2].copy()
    heights, progress = [], []
    for seed in range(200):
        obs, _ = env.reset(seed=seed)
        start, goal = obs["achieved_goal"][:2], obs["desired_goal"]
        heights.append(goal[2])
        # In xy: a point of the segment from the start to the centre moved by at most 5 cm per axis.
        axis = centre - start
        along = np.dot(goal[:2] - start, axis) / np.dot(axis, axis)
        across = np.linalg.norm(goal[:2] - start - along * axis)
        assert across <= 0.05 * np.sqrt(2) + 1e-9
        progress.append(along)
    assert 0.03 <= min(heights) < 0.035 and 0.115 < max(heights) <= 0.12, "uniform heights in [0.03, 0.12]"
    assert min(progress) < 0.1 and max(progress) > 0.9, "the whole segment is covered"
    assert SawyerGoalEnv("bin").reset(seed=0)[0]["desired_goal"][2] < 0.031, "table goals stay at the cube's height"
    with pytest.raises(ValueError, match="bin_goals"):
        SawyerGoalEnv("bin", bin_goals="shelf")


@pytest.mark.parametrize("task", TASKS)
def test_success_within_five_centimetres_on_hand_placed_states(task):
    env = SawyerGoalEnv(task)
    xy = np.array([0.0, 0.7]) if task == "push" else np.array([0.12, 0.7])  # the bin's cube in the target bin
    start = env.reset(options={"object": xy})[1]["achieved_position"]
    for offset, success in ((0.0, True), (0.04, True), (0.06, False)):
        obs, info = env.reset(options={"object": xy, "goal": start + np.array([offset, 0.0, 0.0])})
        assert info["is_success"] == success
        obs, reward, _, _, info = env.step(np.zeros(4, dtype=np.float32))
        assert info["is_success"] == success and reward == (0.0 if success else -1.0)
        assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
    # Through the simulator: the object moved onto the goal 6 cm away is a success.
    env.data.qpos[9:12] = obs["desired_goal"]
    env.data.qvel[9:15] = 0.0
    mujoco.mj_forward(env.model, env.data)
    obs, reward, _, _, info = env.step(np.zeros(4, dtype=np.float32))
    assert info["is_success"] and reward == 0.0
    assert np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]) < 0.01


@pytest.mark.parametrize("task", TASKS)
def test_hold_goal_commands_the_hand_where_it_is_exactly_while_the_object_is_at_the_goal(task):
    env, paper = SawyerGoalEnv(task, goal="state", hold=True), SawyerGoalEnv(task, goal="state")
    xy = np.array([0.0, 0.7]) if task == "push" else np.array([0.12, 0.7])
    start = env.reset(options={"object": xy})[1]["achieved_position"]
    for offset in (0.0, 0.04, 0.06, 0.2):
        options = {"object": xy, "goal": start + np.array([offset, 0.0, 0.0])}
        obs, info = env.reset(options=options)
        np.testing.assert_array_equal(obs["observation"], paper.reset(options=options)[0]["observation"])
        for _ in range(3):
            state, goal = obs["observation"], obs["desired_goal"]
            np.testing.assert_array_equal(goal[4:7], env._goal)
            if info["is_success"]:  # the hand and the gripper where they are
                np.testing.assert_array_equal(goal[:4], state[:4])
            else:  # the paper's: the hand at the target, the gripper at its commanded opening
                np.testing.assert_array_equal(goal[:4], paper._obs()["desired_goal"][:4])
            assert info["is_success"] == (offset < 0.05)
            obs, _, _, _, info = env.step(np.zeros(4, dtype=np.float32))
    for kwargs in ({"goal": "object"}, {"goal": "state", "goal_dims": 4}):
        with pytest.raises(ValueError, match="hold=True commands the hand"):
            SawyerGoalEnv(task, hold=True, **kwargs)


def test_compute_reward_batch_equals_per_sample_state_and_image():
    env = SawyerGoalEnv("push")
    rng = np.random.default_rng(0)
    achieved = rng.uniform(-0.1, 0.1, size=(50, 3))
    desired = achieved + rng.normal(size=(50, 3)) / np.sqrt(3) * rng.uniform(0.0, 0.1, size=(50, 1))
    truth = (np.linalg.norm(achieved - desired, axis=-1) < 0.05) - 1.0
    batch = env.compute_reward(achieved, desired, None)
    assert batch.dtype == np.float64 and 0 < (batch == 0).sum() < 50
    np.testing.assert_array_equal(batch, truth)
    np.testing.assert_array_equal([env.compute_reward(a, d, None) for a, d in zip(achieved, desired, strict=True)], truth)
    # The image version reads the positions from the infos: one dict, an array of them, or a list.
    image_env = SawyerGoalEnv("push", image=True)
    frames = np.zeros((50, 64, 64, 3), dtype=np.uint8)
    infos = [goal_info(frames[0], frames[0], a, d) for a, d in zip(achieved, desired, strict=True)]  # positions, digests
    np.testing.assert_array_equal(image_env.compute_reward(frames, frames, np.array(infos)), truth)
    np.testing.assert_array_equal(image_env.compute_reward(frames, frames, infos), truth)
    np.testing.assert_array_equal([image_env.compute_reward(frames[0], frames[0], info) for info in infos], truth)
    with pytest.raises(ValueError, match="one dict per pair"):
        image_env.compute_reward(frames, frames, [{}] * 49)
    obs, info = image_env.reset(seed=0)
    other, other_info = image_env.reset(seed=1)
    assert image_env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == float(info["is_success"]) - 1.0
    # A relabelled goal, another image the env returned, is scored by the position behind it, with or without info.
    expected = sparse_reward(info["achieved_position"], other_info["desired_position"], 0.05)
    assert image_env.compute_reward(obs["achieved_goal"], other["desired_goal"], info) == expected
    assert image_env.compute_reward(obs["achieved_goal"], other["desired_goal"], None) == expected
    with pytest.raises(ValueError, match="neither"):
        image_env.compute_reward(obs["achieved_goal"], 255 - other["desired_goal"], info)


@pytest.mark.parametrize("task", TASKS)
def test_goal_image_is_the_scene_at_the_goal_and_restores_the_simulator(task):
    env = SawyerGoalEnv(task, image=True)
    obs, info = env.reset(seed=2)
    assert obs["observation"].shape == obs["desired_goal"].shape == (64, 64, 3) and obs["desired_goal"].dtype == np.uint8
    assert np.abs(obs["desired_goal"].astype(int) - obs["observation"]).sum() > 0
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    before = np.empty(mujoco.mj_stateSize(env.model, spec))
    mujoco.mj_getState(env.model, env.data, before, spec)
    again = env._render_goal()
    after = np.empty_like(before)
    mujoco.mj_getState(env.model, env.data, after, spec)
    np.testing.assert_array_equal(before, after)
    np.testing.assert_array_equal(again, obs["desired_goal"])
    np.testing.assert_array_equal(env.render_scene(), obs["observation"])  # derived positions restored too
    # The image version follows the state version's trajectory exactly, goal rendering and all.
    state_env = SawyerGoalEnv(task)
    state_env.reset(seed=2)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(20, 4)).astype(np.float32)
    for action in actions:
        _, _, _, _, info = env.step(action)
        _, _, _, _, state_info = state_env.step(action)
        np.testing.assert_array_equal(info["achieved_position"], state_info["achieved_position"])
    # The goal image is what the camera sees with the object at the goal (hand back at its start).
    env.reset(seed=2)
    env.data.qpos[9:12] = info["desired_position"]
    mujoco.mj_forward(env.model, env.data)
    np.testing.assert_array_equal(env.render_scene(), obs["desired_goal"])


@pytest.mark.parametrize("task", TASKS)
def test_random_policy_success_rate(task):
    """Recorded in docs/guide/tasks.md (the image versions have the same dynamics and goals)."""
    env_id = "sb3_contrastive/SawyerPush-v0" if task == "push" else "sb3_contrastive/SawyerBin-v0"
    any_step, final = random_policy_success(env_id, 20)
    # Random actions solve exactly the episodes that start solved (a goal within 5 cm of the object's start).
    env = gym.make(env_id)
    starts = [env.reset(seed=episode)[0] for episode in range(20)]
    solved = np.mean([np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]) < 0.05 for obs in starts])
    assert any_step == final == solved
    assert solved == (0.0 if task == "push" else 0.15)  # the tasks page's 0.28 is over 50 episodes


@pytest.mark.parametrize("env_id", SAWYER_IDS)
def test_contrastive_rl_runs_on_every_sawyer_task(env_id):
    image = "Image" in env_id
    model = ContrastiveRL("MultiInputPolicy", gym.make(env_id), learning_starts=200, **TINY_KWARGS).learn(400)
    assert model._n_updates > 0
    if image:
        assert model.replay_buffer.observations["observation"].dtype == np.uint8
