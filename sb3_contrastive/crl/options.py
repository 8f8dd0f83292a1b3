"""Options that a configuration of ContrastiveRL would not use: refused when the model is made, not ignored."""

from collections.abc import Callable
from typing import Any

from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space

from sb3_contrastive.crl.decoders import HA_SCHMIDHUBER_CHANNELS
from sb3_contrastive.crl.losses import CRITIC_LOSSES, INFONCE_DIRECTIONS

Settings = dict[str, Any]
# ContrastiveRL's arguments: (name, value at which it is left unset, whether a configuration uses it, what uses it).
# "policy_kwargs" entries count as set when named.
ALGORITHM_OPTIONS: list[tuple[str, Any, Callable[[Settings], bool], str]] = [
    (
        "logsumexp_coef",
        1e-2,
        lambda s: s["loss"] in INFONCE_DIRECTIONS,
        f"only the InfoNCE losses {tuple(INFONCE_DIRECTIONS)} have it",
    ),
    ("tau", 0.005, lambda s: CRITIC_LOSSES[s["loss"]].td, "only the TD losses keep a Polyak target critic"),
    (
        "target_entropy",
        "auto",
        lambda s: str(s["ent_coef"]).startswith("auto"),
        "only a learned ent_coef ('auto') has a target",
    ),
]
REPR_DIM = 64  # ContrastivePolicy's repr_dim
# The policy's (ContrastivePolicy's defaults as the unset values).
POLICY_OPTIONS: list[tuple[str, Any, Callable[[Settings, Settings], bool], str]] = [
    ("initial_temperature", 0.1, lambda s, p: p.get("energy") == "cosine", "only the 'cosine' energy has a temperature"),
    ("density_min_std", 0.01, lambda s, p: s["loss"] == "model_based", "only loss='model_based' fits a density"),
    (
        "decoder_channels",
        HA_SCHMIDHUBER_CHANNELS,
        lambda s, p: s["loss"] == "model_based",
        "only loss='model_based' draws images",
    ),
    (
        "energy",
        "dot",
        lambda s, p: s["loss"] != "model_based",
        "loss='model_based' scores goals by its density, not an energy",
    ),
    ("normalize_repr", False, lambda s, p: s["loss"] != "model_based", "loss='model_based' has no goal representation"),
    ("repr_activation_fn", None, lambda s, p: s["loss"] != "model_based", "loss='model_based' has no goal representation"),
    ("target_critic", False, lambda s, p: CRITIC_LOSSES[s["loss"]].td, "only the TD losses read a target critic"),
    (
        "goal_conditioned_critic",
        False,
        lambda s, p: s["loss"] == "td_infonce",
        "only TD InfoNCE's phi reads the commanded goal (loss='td_infonce')",
    ),
]


def check_options(settings: Settings, policy_kwargs: Settings, observation_space: spaces.Space | None) -> None:
    """
    :param settings: ContrastiveRL's arguments by name (``loss``, ``tau``, ...), as the user gave them
    :param policy_kwargs: The policy's keyword arguments, as the user gave them
    :param observation_space: The env's observation space (None without an env)
    :raises ValueError: naming the first option that the configuration would not use, and why
    """
    if settings["loss"] not in CRITIC_LOSSES:
        raise ValueError(f"Unknown critic loss {settings['loss']!r}: choose one of {tuple(CRITIC_LOSSES)}.")
    # (option, the value to leave it at, what uses it)
    unused = [
        (name, unset, why) for name, unset, used, why in ALGORITHM_OPTIONS if settings[name] != unset and not used(settings)
    ]
    unused += [
        (name, unset, why)
        for name, unset, used, why in POLICY_OPTIONS
        if policy_kwargs.get(name, unset) != unset and not used(settings, policy_kwargs)
    ]
    goal = None if observation_space is None else observation_space[policy_kwargs.get("goal_key", "desired_goal")]  # type: ignore[index]
    # The density of vector goals sizes its output from the goal; the image density's latent is repr_dim.
    vector_density = settings["loss"] == "model_based" and goal is not None and not is_image_space(goal)
    if vector_density and policy_kwargs.get("repr_dim", REPR_DIM) != REPR_DIM:
        unused.append(
            ("repr_dim", REPR_DIM, "loss='model_based' on vector goals sizes phi from density_components and the goal")
        )
    if CRITIC_LOSSES[settings["loss"]].td and policy_kwargs.get("target_critic", True) is not True:
        unused.append(("target_critic", True, f"loss={settings['loss']!r} bootstraps from a target critic"))
    for name, value, why in unused[:1]:
        raise ValueError(
            f"{name} is set, which this configuration cannot honour: {why}; leave it at {value!r} (or unset) or change "
            "the configuration."
        )
