"""Goals laid out as the paper's code lays them out: Fetch (FetchStateGoal) and sawyer (goal="state"); at-rest goals."""

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest
from stable_baselines3 import SAC, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env

import sb3_contrastive  # noqa: F401  (registers the sawyer ids)
from sb3_contrastive import ContrastiveRL
from sb3_contrastive.common.evaluation import GoalDistanceInfo
from sb3_contrastive.envs.state_goals import AtRestGoal, FetchStateGoal, StateGoalWrapper
from tests.goal_envs import TINY_KWARGS

gym.register_envs(gymnasium_robotics)


def rollout(env: gym.Env, n_steps: int, seed: int = 0) -> list[tuple[dict[str, np.ndarray], dict]]:
    env.action_space.seed(seed)
    steps = [env.reset(seed=seed)]
    steps += [env.step(env.action_space.sample())[::4] for _ in range(n_steps)]
    return steps


@pytest.mark.parametrize("env_id", ["FetchPush-v4", "FetchPickAndPlace-v4"])
def test_fetch_object_tasks_goal_is_the_whole_state_and_the_target_twice(env_id):
    plain, wrapped = gym.make(env_id), FetchStateGoal(gym.make(env_id))
    assert wrapped.observation_space["achieved_goal"].shape == wrapped.observation_space["desired_goal"].shape == (25,)
    for (obs, info), (plain_obs, plain_info) in zip(rollout(wrapped, 20), rollout(plain, 20), strict=True):
        np.testing.assert_array_equal(obs["observation"], plain_obs["observation"])
        np.testing.assert_array_equal(obs["achieved_goal"], plain_obs["observation"])
        target = plain_obs["desired_goal"]
        np.testing.assert_array_equal(obs["desired_goal"], np.concatenate([target, target, np.zeros(19)]))
        np.testing.assert_array_equal(obs["achieved_goal"][3:6], plain_obs["achieved_goal"]), "the block's slot"
        assert info.get("is_success") == plain_info.get("is_success")


def test_fetch_gripper_free_goal_leaves_out_where_the_gripper_is():
    plain, wrapped = gym.make("FetchPush-v4"), FetchStateGoal(gym.make("FetchPush-v4"), gripper="free")
    # Not the gripper's xyz (0:3), nor the block's offset from it (6:9).
    kept = [*range(3, 6), *range(9, 25)]
    assert wrapped.observation_space["achieved_goal"].shape == (19,) and wrapped.success_slot == slice(0, 3)
    for (obs, info), (plain_obs, plain_info) in zip(rollout(wrapped, 20), rollout(plain, 20), strict=True):
        np.testing.assert_array_equal(obs["achieved_goal"], plain_obs["observation"][kept])
        np.testing.assert_array_equal(obs["desired_goal"], np.concatenate([plain_obs["desired_goal"], np.zeros(16)]))
        assert info.get("is_success") == plain_info.get("is_success")
    # The reward is still the env's on the block.
    achieved, desired = obs["achieved_goal"], obs["desired_goal"]
    assert wrapped.compute_reward(achieved, desired, None) == plain.unwrapped.compute_reward(
        plain_obs["achieved_goal"], plain_obs["desired_goal"], None
    )
    with pytest.raises(ValueError, match="Unknown gripper goal 'above'"):
        FetchStateGoal(gym.make("FetchPush-v4"), gripper="above")


def test_fetch_gripper_behind_goal_commands_the_gripper_short_of_the_target_on_the_line_of_the_push():
    plain, wrapped = gym.make("FetchPush-v4"), FetchStateGoal(gym.make("FetchPush-v4"), gripper="behind")
    for seed in (0, 1):
        steps, plain_steps = rollout(wrapped, 20, seed), rollout(plain, 20, seed)
        start, target = plain_steps[0][0]["observation"][3:6], plain_steps[0][0]["desired_goal"]
        direction = np.array([*(target - start)[:2], 0.0]) / np.linalg.norm((target - start)[:2])
        for (obs, info), (plain_obs, plain_info) in zip(steps, plain_steps, strict=True):
            np.testing.assert_array_equal(obs["achieved_goal"], plain_obs["observation"])
            goal = obs["desired_goal"]
            # Fixed for the episode: the gripper 4.5 cm short of the target, level with it, the block 4.5 cm ahead.
            np.testing.assert_allclose(goal[0:3], target - 0.045 * direction, atol=1e-12)
            np.testing.assert_allclose(goal[3:6], target)
            np.testing.assert_allclose(goal[6:9], 0.045 * direction, atol=1e-12)
            np.testing.assert_allclose(goal[6:9], goal[3:6] - goal[0:3], atol=1e-12)  # the offset matches the slots
            assert not goal[9:].any() and info.get("is_success") == plain_info.get("is_success")
    # A new episode takes its own block's line.
    assert not np.allclose(
        rollout(wrapped, 0, 0)[0][0]["desired_goal"][0:3], rollout(wrapped, 0, 1)[0][0]["desired_goal"][0:3]
    )


def test_fetch_hold_goal_commands_the_gripper_where_it_is_exactly_while_the_block_is_at_its_target():
    wrapped = FetchStateGoal(gym.make("FetchPush-v4"), hold=True)
    paper = FetchStateGoal(gym.make("FetchPush-v4"))
    obs, _ = wrapped.reset(seed=0)
    assert np.linalg.norm(obs["observation"][3:6] - wrapped.unwrapped.goal) > 0.05, "the block starts away from its target"
    np.testing.assert_array_equal(obs["desired_goal"], paper.reset(seed=0)[0]["desired_goal"])  # the paper's goal there
    # The target put 2 cm from the block, then 10 cm from where the block is at step 20.
    wrapped.unwrapped.goal = obs["observation"][3:6] + np.array([0.02, 0.0, 0.0])
    wrapped.action_space.seed(0)
    held = []
    for step in range(40):
        if step == 20:
            wrapped.unwrapped.goal = obs["observation"][3:6] + np.array([0.0, 0.1, 0.0])
        obs, _, _, _, info = wrapped.step(wrapped.action_space.sample())
        state, goal, target = obs["observation"], obs["desired_goal"], wrapped.unwrapped.goal
        np.testing.assert_array_equal(goal[3:6], target)
        assert not goal[9:].any()
        at_goal = bool(info["is_success"])
        held.append(at_goal)
        # At the target (the env's success, exactly): the gripper commanded where it is; elsewhere onto the target.
        np.testing.assert_array_equal(goal[0:3], state[0:3] if at_goal else target)
        np.testing.assert_array_equal(goal[6:9], state[6:9] if at_goal else np.zeros(3))
        assert wrapped.compute_reward(obs["achieved_goal"], goal, None) == (0.0 if at_goal else -1.0)
    assert any(held) and not all(held), "the rollout is at the target and away from it"
    for gripper in ("free", "target"):
        with pytest.raises(ValueError, match=r"hold=True .* needs an object task"):
            FetchStateGoal(gym.make("FetchReach-v4" if gripper == "target" else "FetchPush-v4"), gripper=gripper, hold=True)


def test_fetch_hold_goal_with_the_gripper_behind_holds_it_where_it_is_at_the_target():
    wrapped = FetchStateGoal(gym.make("FetchPush-v4"), gripper="behind", hold=True)
    obs, _ = wrapped.reset(seed=1)
    behind = obs["desired_goal"][0:3].copy()
    np.testing.assert_allclose(
        behind, FetchStateGoal(gym.make("FetchPush-v4"), gripper="behind").reset(seed=1)[0]["desired_goal"][0:3]
    )
    wrapped.unwrapped.goal = obs["observation"][3:6].copy()
    obs, _, _, _, info = wrapped.step(np.zeros(4))
    assert info["is_success"]
    np.testing.assert_array_equal(obs["desired_goal"][0:3], obs["observation"][0:3])
    np.testing.assert_array_equal(obs["desired_goal"][6:9], obs["observation"][6:9])


def test_fetch_reach_goal_stays_the_gripper():
    obs, _ = FetchStateGoal(gym.make("FetchReach-v4")).reset(seed=0)
    plain, _ = gym.make("FetchReach-v4").reset(seed=0)
    for key in plain:
        np.testing.assert_array_equal(obs[key], plain[key])


def test_fetch_state_goal_reward_is_the_envs_on_the_block():
    wrapped = FetchStateGoal(gym.make("FetchPush-v4"))
    steps = rollout(wrapped, 30)
    achieved = np.stack([obs["achieved_goal"] for obs, _ in steps])
    # Relabelled goals: every achieved state as the goal of every other, plus targets moved by 1-10 cm.
    rng = np.random.default_rng(0)
    desired = np.concatenate(
        [achieved[rng.permutation(len(achieved))], np.stack([steps[0][0]["desired_goal"]] * len(achieved))]
    )
    desired[len(achieved) :, 3:6] = achieved[:, 3:6] + rng.uniform(-0.1, 0.1, size=(len(achieved), 3))
    achieved = np.concatenate([achieved, achieved])
    expected = wrapped.unwrapped.compute_reward(achieved[:, 3:6], desired[:, 3:6], None)
    np.testing.assert_array_equal(wrapped.compute_reward(achieved, desired, None), expected)
    assert 0 < (expected == 0).sum() < len(expected), "both outcomes occur"
    # Through the wrappers, as HER calls it.
    vec_env = make_vec_env("FetchPush-v4", wrapper_class=FetchStateGoal)
    np.testing.assert_array_equal(vec_env.env_method("compute_reward", achieved, desired, None)[0], expected)


def test_state_goal_wrapper_refuses_slots_that_do_not_fit():
    with pytest.raises(ValueError, match="does not hold"):
        StateGoalWrapper(gym.make("FetchPush-v4"), slice(0, 25), [slice(0, 2)], slice(3, 6))
    with pytest.raises(TypeError, match="Dict space"):
        StateGoalWrapper(gym.make("Pendulum-v1"), slice(0, 3), [slice(0, 3)], slice(0, 3))


def test_at_rest_goal_appends_the_speeds_and_commands_zeros():
    """ArmReach's goal, fingertip xy and the joint speeds (observation entries 4 and 5): the target at rest."""
    plain = gym.make("sb3_contrastive/ArmReach-v0")
    wrapped = GoalDistanceInfo(AtRestGoal(gym.make("sb3_contrastive/ArmReach-v0")))  # the speeds it declares
    np.testing.assert_array_equal(wrapped.get_wrapper_attr("rest_indices"), [4, 5])
    assert wrapped.observation_space["achieved_goal"].shape == wrapped.observation_space["desired_goal"].shape == (4,)
    moving = 0
    for step, ((obs, info), (plain_obs, plain_info)) in enumerate(zip(rollout(wrapped, 20), rollout(plain, 20), strict=True)):
        np.testing.assert_array_equal(obs["observation"], plain_obs["observation"])
        np.testing.assert_array_equal(obs["achieved_goal"], [*plain_obs["achieved_goal"], *plain_obs["observation"][4:6]])
        np.testing.assert_array_equal(obs["desired_goal"], [*plain_obs["desired_goal"], 0.0, 0.0])
        assert info["is_success"] == plain_info["is_success"]
        distance = np.linalg.norm(plain_obs["achieved_goal"] - plain_obs["desired_goal"])
        assert step == 0 or info["goal_distance"] == pytest.approx(distance), "measured on the position, as success is"
        moving += bool(np.abs(obs["achieved_goal"][2:]).max() > 0.1)
    assert moving > 10, "the speed entries vary: the rollout tests the layout"
    # Relabelled goals (HER): the env's reward on the position, whatever the speeds of either goal.
    achieved = np.array([[0.3, 0.2, 2.0, -1.0], [0.3, 0.2, 0.0, 0.0], [0.3, 0.2, 0.0, 0.0]], dtype=np.float32)
    desired = np.array([[0.3, 0.24, 0.0, 0.0], [0.3, 0.24, 3.0, 3.0], [0.3, 0.26, 0.0, 0.0]], dtype=np.float32)
    assert wrapped.unwrapped.compute_reward(achieved[:, :2], desired[:, :2], None).tolist() == [0.0, 0.0, -1.0]
    vec_env = make_vec_env("sb3_contrastive/ArmReach-v0", wrapper_class=AtRestGoal, wrapper_kwargs={"rest_indices": [4, 5]})
    assert vec_env.env_method("compute_reward", achieved, desired, None)[0].tolist() == [0.0, 0.0, -1.0]
    for bad in ([], [8], [-1]):
        with pytest.raises(ValueError, match="rest_indices"):
            AtRestGoal(gym.make("sb3_contrastive/ArmReach-v0"), rest_indices=bad)
    with pytest.raises(TypeError, match="Dict space"):
        AtRestGoal(gym.make("Pendulum-v1"), rest_indices=[1])
    with pytest.raises(ValueError, match="velocity_indices"):
        AtRestGoal(gym.make("sb3_contrastive/PointReach-v0"))


@pytest.mark.parametrize(("task", "hand_offset", "gripper"), [("push", 0.0, 0.5), ("bin", 0.03, 0.4)])
def test_sawyer_state_goal_layout(task, hand_offset, gripper):
    env = gym.make(f"sb3_contrastive/Sawyer{task.capitalize()}StateGoal-v0")  # registered with goal="state"
    plain = gym.make(f"sb3_contrastive/Sawyer{task.capitalize()}-v0")
    assert env.observation_space["desired_goal"].shape == (7,)
    for (obs, info), (plain_obs, plain_info) in zip(rollout(env, 10), rollout(plain, 10), strict=True):
        np.testing.assert_array_equal(obs["observation"], plain_obs["observation"])
        np.testing.assert_array_equal(obs["achieved_goal"], plain_obs["observation"][:7])  # hand, gripper, object
        target = plain_obs["desired_goal"]
        np.testing.assert_allclose(obs["desired_goal"], [*(target + np.array([0.0, 0.0, hand_offset])), gripper, *target])
        assert info.get("is_success") == plain_info.get("is_success")
    # The final distance that evaluations report is the object's too, the part that decides success.
    measured = GoalDistanceInfo(gym.make(f"sb3_contrastive/Sawyer{task.capitalize()}StateGoal-v0"))
    (obs, info), *_ = rollout(measured, 0)
    obs, _, _, _, info = measured.step(measured.action_space.sample())
    assert info["goal_distance"] == pytest.approx(np.linalg.norm(obs["achieved_goal"][4:7] - obs["desired_goal"][4:7]))
    # The reward reads the object's entries only: a goal whose hand and gripper entries differ still counts.
    goal = obs["desired_goal"].copy()
    at_goal = np.concatenate([obs["achieved_goal"][:4], goal[4:7]])
    assert env.unwrapped.compute_reward(np.stack([at_goal, obs["achieved_goal"]]), np.stack([goal, goal]), None).tolist() == [
        0.0,
        plain.unwrapped.compute_reward(plain_obs["achieved_goal"], plain_obs["desired_goal"], None),
    ]
    with pytest.raises(ValueError, match="goal"):
        gym.make(f"sb3_contrastive/Sawyer{task.capitalize()}-v0", goal="state", image=True)


@pytest.mark.parametrize("goal_dims", [1, 4, 7])
def test_sawyer_goal_dims_are_the_state_goal_cut_short(goal_dims):
    """Appendix F.2's goals: the 7-d goal's first entries, reached when the whole cut goal is within 5 cm."""
    env = GoalDistanceInfo(gym.make(f"sb3_contrastive/SawyerPushGoalDims{goal_dims}-v0"))
    full = gym.make("sb3_contrastive/SawyerPushStateGoal-v0")
    assert env.observation_space["desired_goal"].shape == (goal_dims,)
    for step, ((obs, info), (full_obs, _)) in enumerate(zip(rollout(env, 10), rollout(full, 10), strict=True)):
        np.testing.assert_array_equal(obs["observation"], full_obs["observation"])
        for key in ("achieved_goal", "desired_goal"):
            np.testing.assert_array_equal(obs[key], full_obs[key][:goal_dims])
        distance = np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"])
        assert info["is_success"] == (distance < 0.05)
        assert step == 0 or info["goal_distance"] == pytest.approx(distance)  # reported after each step
    # Relabelled goals: the reward of a goal at 4 cm from the achieved one, and at 6 cm.
    achieved = obs["achieved_goal"]
    near, far = (achieved + offset / np.sqrt(goal_dims) for offset in (0.04, 0.06))
    reward = env.unwrapped.compute_reward(np.stack([achieved, achieved]), np.stack([near, far]), None)
    assert reward.tolist() == [0.0, -1.0]
    for kwargs in ({"goal": "state", "goal_dims": 0}, {"goal": "state", "goal_dims": 8}, {"goal_dims": 3}):
        with pytest.raises(ValueError, match="goal_dims"):
            gym.make("sb3_contrastive/SawyerPush-v0", **kwargs)


def test_sawyer_state_goal_hand_entries_are_reachable():
    # Push reads the fingertips' midpoint, as the paper's code does: lowered onto the table, the hand gets to
    # the puck's height, where the commanded goal puts it (the hand body, 4.5 cm above the fingertips, stops
    # 2.7 cm above that height).
    env = gym.make("sb3_contrastive/SawyerPushStateGoal-v0")
    obs, _ = env.reset(seed=0)
    for _ in range(40):
        obs, *_ = env.step(np.array([0.0, 0.0, -1.0, 0.0], dtype=np.float32))
    np.testing.assert_array_equal(obs["observation"][:3], env.unwrapped.sawyer.tcp_center)
    assert abs(obs["achieved_goal"][2] - obs["desired_goal"][2]) < 0.02
    assert env.unwrapped.data.body("hand").xpos[2] > obs["desired_goal"][2] + 0.02
    # Bin reads the hand body, as that task's code does (its commanded hand is 3 cm above the goal).
    bin_env = gym.make("sb3_contrastive/SawyerBinStateGoal-v0")
    obs, _ = bin_env.reset(seed=0)
    np.testing.assert_array_equal(obs["observation"][:3], bin_env.unwrapped.data.body("hand").xpos)


@pytest.mark.slow
def test_contrastive_rl_and_her_train_on_state_goals():
    env = make_vec_env("FetchPush-v4", n_envs=2, wrapper_class=FetchStateGoal)
    model = ContrastiveRL("MultiInputPolicy", env, learning_starts=100, **TINY_KWARGS).learn(300)
    goals = model.replay_buffer.sample(16).goals
    assert goals.shape == (16, 25), "psi reads whole future states"
    SAC("MultiInputPolicy", env, learning_starts=100, batch_size=16, replay_buffer_class=HerReplayBuffer, device="cpu").learn(
        200
    )
