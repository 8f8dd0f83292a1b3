"""Read an rl-zoo entry of an agent (ContrastiveRL's shipped config, or a baseline's) into keyword arguments."""

import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
import yaml
from sb3_contrib import TQC
from stable_baselines3 import SAC, TD3, HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise
from torch import nn

from sb3_contrastive import GCBC, ContrastiveRL

ROOT = Path(__file__).resolve().parents[1]
ZOO_FILE = ROOT / "zoo_hyperparams" / "contrastive_rl.yml"
# Algorithm name -> (class, rl-zoo hyperparameter file).
ALGORITHMS: dict[str, tuple[type[BaseAlgorithm], Path]] = {
    "contrastive_rl": (ContrastiveRL, ZOO_FILE),
    "gcbc": (GCBC, ROOT / "zoo_hyperparams" / "gcbc.yml"),
    "sac_her": (SAC, ROOT / "benchmarks" / "baselines" / "sac_her.yml"),
    "td3_her": (TD3, ROOT / "benchmarks" / "baselines" / "td3_her.yml"),
    # sb3-contrib's TQC + HER: rl-zoo's Fetch entries (for a GPU), and the same scaled down for a CPU.
    "tqc_her": (TQC, ROOT / "benchmarks" / "baselines" / "tqc_her.yml"),
    "tqc_her_cpu": (TQC, ROOT / "benchmarks" / "baselines" / "tqc_her_cpu.yml"),
}
# Keys of the rl-zoo format that are not arguments of the algorithm.
ZOO_ONLY = {"n_timesteps", "policy", "frame_stack", "callback", "monitor_kwargs"}
# Keys that say how to build the envs (kept by load_hyperparams, consumed by train_eval.make_envs):
# rl-zoo's normalize, n_envs, env_wrapper and env_kwargs, and vec_env_class ("dummy" or "subproc", rl-zoo's --vec-env).
ENV_KEYS = ("normalize", "n_envs", "env_wrapper", "env_kwargs", "vec_env_class")
# Yaml strings that rl-zoo evaluates, with the names its entries use.
EVALUATED = {"policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs", "normalize"}


def yaml_entry(env_id: str, algo: str = "contrastive_rl") -> dict[str, Any]:
    """
    :param env_id: An env id with an entry in the algorithm's hyperparameter file
    :param algo: A key of ``ALGORITHMS``
    :return: The entry as the yaml file holds it (its strings not evaluated)
    """
    entries = yaml.safe_load(ALGORITHMS[algo][1].read_text())
    if env_id not in entries:
        raise KeyError(
            f"{ALGORITHMS[algo][1].name} has no entry for {env_id}: add one (rl-zoo format) to benchmark {algo} on it."
        )
    return entries[env_id]


def load_hyperparams(
    env_id: str, algo: str = "contrastive_rl", entry: dict[str, Any] | None = None
) -> tuple[int, dict[str, Any]]:
    """
    :param env_id: An env id with an entry in the algorithm's hyperparameter file
    :param algo: A key of ``ALGORITHMS``
    :param entry: The entry to read instead of the file's (``yaml_entry``'s, as a run recorded it)
    :return: The entry's ``n_timesteps`` and its algorithm keyword arguments; rl-zoo's ``noise_type`` /
        ``noise_std`` (see ``make_action_noise``) and the env keys ``ENV_KEYS`` are kept as they are
    """
    entry = evaluate_strings(yaml_entry(env_id, algo) if entry is None else entry)
    return int(entry["n_timesteps"]), {key: value for key, value in entry.items() if key not in ZOO_ONLY}


def evaluate_strings(entry: dict[str, Any]) -> dict[str, Any]:
    """
    :param entry: Hyperparameters as an rl-zoo yaml (or a command line) gives them
    :return: The same, with the strings of the keys rl-zoo evaluates (``policy_kwargs``, ...) evaluated
    """
    entry = dict(entry)
    for key in EVALUATED & entry.keys():
        if isinstance(entry[key], str):
            # rl-zoo's convention for these keys, with the names its exp_manager has: torch as th (optimizers) and nn.
            entry[key] = eval(entry[key], {"HerReplayBuffer": HerReplayBuffer, "nn": nn, "th": th})
    return entry


def make_action_noise(hyperparams: dict[str, Any], n_actions: int) -> dict[str, Any]:
    """
    :param hyperparams: Keyword arguments from ``load_hyperparams``
    :param n_actions: Dimension of the action space
    :return: The keyword arguments with rl-zoo's ``noise_type: normal`` / ``noise_std`` turned into ``action_noise``
    """
    hyperparams = dict(hyperparams)
    noise_type, noise_std = hyperparams.pop("noise_type", None), hyperparams.pop("noise_std", 0.0)
    if noise_type is not None:
        if noise_type != "normal":
            raise ValueError(f"noise_type {noise_type!r} is not supported by the benchmarks: use 'normal'.")
        hyperparams["action_noise"] = NormalActionNoise(np.zeros(n_actions), noise_std * np.ones(n_actions))
    return hyperparams


def make_wrapper(spec: str | dict[str, dict[str, Any]] | list[Any] | None) -> Callable[[gym.Env], gym.Env] | None:
    """
    :param spec: rl-zoo's ``env_wrapper``: a dotted class name (``"sb3_contrastive.envs.state_goals.FetchStateGoal"``),
        a dict ``{name: kwargs}``, or a list of those, applied in order
    :return: A function that wraps an env, or None for no wrapper
    """
    if spec is None:
        return None
    specs = spec if isinstance(spec, list) else [spec]
    wrappers = []
    for item in specs:
        name, kwargs = next(iter(item.items())) if isinstance(item, dict) else (item, {})
        module_name, _, class_name = name.rpartition(".")
        try:
            wrappers.append((getattr(importlib.import_module(module_name), class_name), kwargs or {}))
        except (ImportError, AttributeError, ValueError) as error:
            raise ValueError(f"env_wrapper {name!r} is not an importable 'module.Class' name: {error}.") from error

    def wrap(env: gym.Env) -> gym.Env:
        for wrapper_class, kwargs in wrappers:
            env = wrapper_class(env, **kwargs)
        return env

    return wrap
