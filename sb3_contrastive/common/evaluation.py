"""Goal-reaching success, "any step" (as the paper reports) and "final step", with SB3's evaluate_policy."""

import time
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.type_aliases import GymEnv


class SuccessTracker:
    """
    ``evaluate_policy`` callback that records, per finished episode, whether ``info["is_success"]``
    held at any step and at the final step.
    """

    def __init__(self) -> None:
        self.any_step: list[bool] = []
        self.final_step: list[bool] = []
        self._running: dict[int, bool] = {}

    def __call__(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        env_idx, info = locals_["i"], locals_["info"]
        success = bool(info.get("is_success", False))
        self._running[env_idx] = self._running.get(env_idx, False) or success
        if locals_["done"]:
            self.any_step.append(self._running.pop(env_idx))
            self.final_step.append(success)


def evaluate_success(
    model: BaseAlgorithm, env: GymEnv, n_eval_episodes: int = 50, deterministic: bool = True
) -> dict[str, float]:
    """
    :param model: The agent to evaluate
    :param env: The env (its ``info`` must hold ``is_success``)
    :param n_eval_episodes: Number of episodes
    :param deterministic: Whether to act deterministically
    :return: ``success_any``, ``success_final`` (fractions of episodes) and ``mean_reward``
    """
    tracker = SuccessTracker()
    rewards, _ = evaluate_policy(
        model, env, n_eval_episodes=n_eval_episodes, deterministic=deterministic, callback=tracker, return_episode_rewards=True
    )
    return {
        "success_any": float(np.mean(tracker.any_step)),
        "success_final": float(np.mean(tracker.final_step)),
        "mean_reward": float(np.mean(rewards)),
    }


class GoalEvalCallback(EvalCallback):
    """
    SB3's ``EvalCallback`` that also logs ``eval/success_any``: the fraction of evaluation episodes that
    reached the goal at any step (``eval/success_rate`` is SB3's final-step success). The history is kept
    in ``success_any_history`` and saved with the other evaluations; ``train_seconds_history`` holds the
    wall-clock seconds of training (evaluations excluded) at each evaluation. ``history()`` returns all of
    it, and ``restore(history)`` (before ``learn``) continues it, e.g. when a run resumes from a checkpoint.
    """

    _restored: dict[str, list] | None = None

    def _init_callback(self) -> None:
        super()._init_callback()
        self.success_any_history: list[float] = []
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
            self.success_any_history = list(self._restored["success_any"])
            self.train_seconds_history = list(self._restored["train_seconds"])
            self._seconds_before = float(self._restored["seconds_now"][0])

    def history(self) -> dict[str, list]:
        """
        :return: The evaluations so far and the training seconds until now, as JSON-serialisable lists
        """
        return {
            "timesteps": [int(t) for t in self.evaluations_timesteps],
            "results": [[float(r) for r in results] for results in self.evaluations_results],
            "lengths": [[int(n) for n in lengths] for lengths in self.evaluations_length],
            "successes": [[bool(s) for s in successes] for successes in self.evaluations_successes],
            "success_any": list(self.success_any_history),
            "train_seconds": list(self.train_seconds_history),
            "seconds_now": [self.train_seconds()],
        }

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
            # Recorded before EvalCallback dumps the logger, so it lands in the same row as eval/success_rate.
            self.success_any_history.append(float(np.mean(self._tracker.any_step)))
            self.logger.record("eval/success_any", self.success_any_history[-1])
            if self.log_path is not None:
                np.savez(self.log_path + "_success_any", success_any=self.success_any_history)

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return super()._on_step()
        self._tracker = SuccessTracker()
        started = time.perf_counter()
        self.train_seconds_history.append(self.train_seconds())
        continue_training = super()._on_step()
        self._eval_seconds += time.perf_counter() - started
        return continue_training
