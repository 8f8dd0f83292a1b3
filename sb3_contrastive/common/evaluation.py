"""
Goal-reaching success, "any step" (as the paper reports) and "final step", the time spent at the goal and the
final distance to it, with SB3's evaluate_policy.
"""

import time
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.type_aliases import GymEnv


class GoalDistanceInfo(gym.Wrapper):
    """
    Add ``info["goal_distance"]``, the Euclidean distance between the achieved and the desired goal after
    each step, over the goal part that decides success: a ``StateGoalWrapper``'s ``success_slot`` (the
    block on Fetch push), else the whole goal. Image goals (more than one axis) get no distance.

    :param env: A goal env with ``achieved_goal`` and ``desired_goal`` observations
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        try:
            self.success_slot: slice = env.get_wrapper_attr("success_slot")
        except AttributeError:
            self.success_slot = slice(None)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        achieved, desired = np.asarray(observation["achieved_goal"]), np.asarray(observation["desired_goal"])
        if achieved.ndim == 1:
            gap = achieved[self.success_slot] - desired[self.success_slot]
            info = {**info, "goal_distance": float(np.linalg.norm(gap))}
        return observation, reward, terminated, truncated, info


class SuccessTracker:
    """
    ``evaluate_policy`` callback that records, per finished episode, whether ``info["is_success"]``
    held at any step and at the final step, the fraction of the episode's steps at which it held (time at
    goal) and, where the env reports it (``GoalDistanceInfo``), ``info["goal_distance"]`` at the final step.
    """

    def __init__(self) -> None:
        self.any_step: list[bool] = []
        self.final_step: list[bool] = []
        self.time_at_goal: list[float] = []
        self.final_distance: list[float] = []
        self._successes: dict[int, list[bool]] = {}

    def __call__(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        env_idx, info = locals_["i"], locals_["info"]
        success = bool(info.get("is_success", False))
        self._successes.setdefault(env_idx, []).append(success)
        if locals_["done"]:
            successes = self._successes.pop(env_idx)
            self.any_step.append(any(successes))
            self.final_step.append(success)
            self.time_at_goal.append(float(np.mean(successes)))
            if "goal_distance" in info:
                self.final_distance.append(float(info["goal_distance"]))

    def summary(self) -> dict[str, float]:
        """
        :return: ``success_any``, ``success_final`` and ``time_at_goal``, means over the finished episodes,
            and ``final_distance`` where every episode reported one
        """
        summary = {
            "success_any": float(np.mean(self.any_step)),
            "success_final": float(np.mean(self.final_step)),
            "time_at_goal": float(np.mean(self.time_at_goal)),
        }
        if self.final_distance and len(self.final_distance) == len(self.any_step):
            summary["final_distance"] = float(np.mean(self.final_distance))
        return summary


def evaluate_success(
    model: BaseAlgorithm, env: GymEnv, n_eval_episodes: int = 50, deterministic: bool = True
) -> dict[str, float]:
    """
    :param model: The agent to evaluate
    :param env: The env (its ``info`` must hold ``is_success``)
    :param n_eval_episodes: Number of episodes
    :param deterministic: Whether to act deterministically
    :return: ``SuccessTracker.summary()`` (success at any and at the final step, time at goal, and the final
        distance where the env reports it) and ``mean_reward``
    """
    tracker = SuccessTracker()
    rewards, _ = evaluate_policy(
        model, env, n_eval_episodes=n_eval_episodes, deterministic=deterministic, callback=tracker, return_episode_rewards=True
    )
    return {**tracker.summary(), "mean_reward": float(np.mean(rewards))}


class GoalEvalCallback(EvalCallback):
    """
    SB3's ``EvalCallback`` that also logs, at each evaluation, ``eval/success_any`` (the fraction of episodes
    that reached the goal at any step; ``eval/success_rate`` is SB3's final-step success), ``eval/time_at_goal``
    (the mean fraction of an episode's steps spent at the goal) and, where the env reports it
    (``GoalDistanceInfo``), ``eval/final_goal_distance``. Their histories are kept in ``success_any_history``,
    ``time_at_goal_history`` and ``final_distance_history`` and saved beside ``evaluations.npz``;
    ``train_seconds_history`` holds the wall-clock seconds of training (evaluations excluded) at each
    evaluation. ``history()`` returns all of it, ``latest()`` the last evaluation, and ``restore(history)`` (before
    ``learn``) continues it, e.g. when a run resumes from a checkpoint.
    """

    _restored: dict[str, list] | None = None
    # SuccessTracker.summary() keys, logged as eval/<scalar name> and kept as <history key> in history()
    METRICS: ClassVar[dict[str, str]] = {
        "success_any": "success_any",
        "time_at_goal": "time_at_goal",
        "final_distance": "final_goal_distance",
    }

    def _init_callback(self) -> None:
        super()._init_callback()
        self.metric_histories: dict[str, list[float]] = {key: [] for key in self.METRICS}
        self.train_seconds_history: list[float] = []
        self._tracker = SuccessTracker()
        self._start = time.perf_counter()
        self._eval_seconds = 0.0
        self._seconds_before = 0.0
        if self._restored is not None:
            self.evaluations_timesteps = list(self._restored["timesteps"])
            self.evaluations_results = list(self._restored["results"])
            self.evaluations_length = list(self._restored["lengths"])
            self.evaluations_successes = list(self._restored["successes"])
            # Checkpoints without time at goal and the final distance (an older format) restore them empty.
            self.metric_histories = {key: list(self._restored.get(key, [])) for key in self.METRICS}
            self.train_seconds_history = list(self._restored["train_seconds"])
            self._seconds_before = float(self._restored["seconds_now"][0])

    @property
    def success_any_history(self) -> list[float]:
        return self.metric_histories["success_any"]

    @property
    def time_at_goal_history(self) -> list[float]:
        return self.metric_histories["time_at_goal"]

    @property
    def final_distance_history(self) -> list[float]:
        return self.metric_histories["final_distance"]

    def history(self) -> dict[str, list]:
        """
        :return: The evaluations so far and the training seconds until now, as JSON-serialisable lists
        """
        return {
            "timesteps": [int(t) for t in self.evaluations_timesteps],
            "results": [[float(r) for r in results] for results in self.evaluations_results],
            "lengths": [[int(n) for n in lengths] for lengths in self.evaluations_length],
            "successes": [[bool(s) for s in successes] for successes in self.evaluations_successes],
            **{key: list(values) for key, values in self.metric_histories.items()},
            "train_seconds": list(self.train_seconds_history),
            "seconds_now": [self.train_seconds()],
        }

    def latest(self) -> dict[str, float]:
        """
        :return: The last evaluation, in ``evaluate_success``'s keys (``final_distance`` where it was recorded)
        """
        if not self.evaluations_timesteps:
            raise RuntimeError("No evaluation has run yet: call latest() after the callback's first evaluation.")
        latest = {
            "success_any": self.success_any_history[-1],
            "success_final": float(np.mean(self.evaluations_successes[-1], dtype=np.float64)),
            "time_at_goal": self.time_at_goal_history[-1],
        }
        if len(self.final_distance_history) == len(self.evaluations_timesteps):
            latest["final_distance"] = self.final_distance_history[-1]
        return {**latest, "mean_reward": float(np.mean(self.evaluations_results[-1]))}

    def restore(self, history: dict[str, list]) -> None:
        """
        :param history: A ``history()`` of an earlier run, continued by this callback's next ``learn``
        """
        self._restored = history

    def train_seconds(self) -> float:
        """
        :return: Wall-clock seconds of training so far, evaluations excluded (restored runs included)
        """
        return self._seconds_before + time.perf_counter() - self._start - self._eval_seconds

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        self._tracker(locals_, globals_)
        if len(self._tracker.any_step) == self.n_eval_episodes:
            # Recorded before EvalCallback dumps the logger, so they land in the same row as eval/success_rate.
            for key, value in self._tracker.summary().items():
                if key in self.METRICS:
                    self.metric_histories[key].append(value)
                    self.logger.record(f"eval/{self.METRICS[key]}", value)
            if self.log_path is not None:
                np.savez(self.log_path + "_goal_metrics", **{k: v for k, v in self.metric_histories.items() if v})

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()
        # A resumed run keeps its evaluations on the grid of env steps it started on.
        self.n_calls = self.model.num_timesteps // self.training_env.num_envs

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return super()._on_step()
        self._tracker = SuccessTracker()
        started = time.perf_counter()
        self.train_seconds_history.append(self.train_seconds())
        continue_training = super()._on_step()
        self._eval_seconds += time.perf_counter() - started
        return continue_training
