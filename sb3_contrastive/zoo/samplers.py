"""Optuna hyperparameter sampler of ContrastiveRL for rl_zoo3's ``-optimize``."""

from typing import Any

import optuna

from sb3_contrastive.crl.losses import CRITIC_LOSSES, INFONCE_DIRECTIONS

NET_ARCH = {"small": [64, 64], "medium": [256, 256], "big": [512, 512]}


def convert_contrastive_rl_params(params: dict[str, Any]) -> dict[str, Any]:
    """
    Turn the sampled values of a trial (``trial.params``) into ContrastiveRL keyword arguments.

    :param params: Sampled values, as ``sample_contrastive_rl_params`` names them
    :return: The constructor's keyword arguments
    """
    params = dict(params)
    policy_kwargs = {"net_arch": NET_ARCH[params.pop("net_arch")]}
    if "repr_dim_pow" in params:  # not sampled for loss="model_based", whose density sizes its own output
        policy_kwargs["repr_dim"] = 2 ** params.pop("repr_dim_pow")
    converted = {
        "gamma": 1 - params.pop("one_minus_gamma"),
        "batch_size": 2 ** params.pop("batch_size_pow"),
        "policy_kwargs": policy_kwargs,
    }
    if params["loss"] not in INFONCE_DIRECTIONS:
        # An entry's logsumexp penalty (the reach entries' InfoNCE has one) back to the default, which other losses
        # do not use: ContrastiveRL refuses an option that its loss ignores.
        converted["logsumexp_coef"] = 1e-2
    return {**params, **converted}


def sample_contrastive_rl_params(
    trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict[str, Any]
) -> dict[str, Any]:
    """
    Sample ContrastiveRL hyperparameters around the paper's Table 2.

    :param trial: The optuna trial
    :param n_actions: Action dimension (unused)
    :param n_envs: Number of envs (unused)
    :param additional_args: rl_zoo3's extra arguments (unused: no HER buffer)
    :return: ContrastiveRL keyword arguments
    """
    params = {
        "learning_rate": trial.suggest_float("learning_rate", 3e-5, 3e-3, log=True),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 0.003, 0.1, log=True),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 6, 10),
        "net_arch": trial.suggest_categorical("net_arch", list(NET_ARCH)),
        "loss": trial.suggest_categorical("loss", list(CRITIC_LOSSES)),
        "random_goal_fraction": trial.suggest_float("random_goal_fraction", 0.0, 1.0),
    }
    if params["loss"] != "model_based":
        params["repr_dim_pow"] = trial.suggest_int("repr_dim_pow", 3, 7)
    return convert_contrastive_rl_params(params)
