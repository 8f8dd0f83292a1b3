"""Robustness of a trained agent to perturbed scenes (the paper's appendix F.5): success on each variant of an env."""

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_contrastive.common.evaluation import evaluate_success


def default_perturbations(env_id: str) -> dict[str, dict[str, Any]]:
    """
    :param env_id: A registered env id
    :return: The Fetch image variants (``sb3_contrastive.envs.fetch_image.PERTURBATIONS``) that apply to
        the env, as keyword arguments of ``gym.make`` (reach has no object, so no ``object_color``)
    """
    from sb3_contrastive.envs.fetch_image import PERTURBATIONS

    task = gym.spec(env_id).kwargs.get("task")
    return {
        name: {"perturbation": name}
        for name, kwargs in PERTURBATIONS.items()
        if task != "reach" or "object_rgba" not in kwargs
    }


def evaluate_perturbations(
    model: BaseAlgorithm,
    env_id: str,
    perturbations: dict[str, dict[str, Any]] | None = None,
    n_eval_episodes: int = 20,
    n_repeats: int = 5,
    seed: int = 0,
    deterministic: bool = True,
) -> dict[str, dict[str, float]]:
    """
    Success of ``model`` on each variant of an env: a fresh ``gym.make(env_id, **kwargs)`` per variant,
    wrapped in SB3's ``Monitor``, evaluated ``n_repeats`` times on ``n_eval_episodes`` episodes. Repeat
    ``i`` seeds the env with ``seed + i``, the same for every variant, so that the variants are compared
    on the same starts and goals wherever the perturbation leaves them unchanged.

    :param model: The agent to evaluate (trained on the original env)
    :param env_id: A registered env id whose ``gym.make`` takes the variants' keyword arguments
    :param perturbations: Variant name -> keyword arguments of ``gym.make``; by default
        ``default_perturbations(env_id)`` (the paper's Fetch variants: original, object colour, table
        colour, arm position)
    :param n_eval_episodes: Episodes per repeat
    :param n_repeats: Repeats per variant (the std is over repeats)
    :param seed: Seed of the first repeat
    :param deterministic: Whether to act deterministically
    :return: Variant name -> ``success_any_mean``, ``success_any_std``, ``success_final_mean``,
        ``success_final_std`` (fractions of episodes that reached the goal at any step / at the final step)
    """
    if perturbations is None:
        perturbations = default_perturbations(env_id)
    results: dict[str, dict[str, float]] = {}
    for name, kwargs in perturbations.items():
        env = DummyVecEnv([lambda kwargs=kwargs: Monitor(gym.make(env_id, **kwargs))])
        any_step, final_step = [], []
        try:
            for repeat in range(n_repeats):
                env.seed(seed + repeat)
                success = evaluate_success(model, env, n_eval_episodes=n_eval_episodes, deterministic=deterministic)
                any_step.append(success["success_any"])
                final_step.append(success["success_final"])
        finally:
            env.close()
        results[name] = {
            "success_any_mean": float(np.mean(any_step)),
            "success_any_std": float(np.std(any_step)),
            "success_final_mean": float(np.mean(final_step)),
            "success_final_std": float(np.std(final_step)),
        }
    return results
