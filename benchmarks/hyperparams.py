"""Read the shipped ``zoo_hyperparams`` entry of an env into ContrastiveRL keyword arguments."""

from pathlib import Path
from typing import Any

import yaml

ZOO_FILE = Path(__file__).resolve().parents[1] / "zoo_hyperparams" / "contrastive_rl.yml"
# Keys of the rl-zoo format that are not arguments of the algorithm.
ZOO_ONLY = {"n_timesteps", "policy", "normalize", "env_wrapper", "frame_stack", "n_envs", "callback", "monitor_kwargs"}


def load_hyperparams(env_id: str) -> tuple[int, dict[str, Any]]:
    """
    :param env_id: An env id with an entry in ``zoo_hyperparams/contrastive_rl.yml``
    :return: The entry's ``n_timesteps`` and its algorithm keyword arguments
    """
    entry = dict(yaml.safe_load(ZOO_FILE.read_text())[env_id])
    if isinstance(entry.get("policy_kwargs"), str):
        entry["policy_kwargs"] = eval(entry["policy_kwargs"])  # rl-zoo's convention for yaml policy_kwargs
    return int(entry["n_timesteps"]), {key: value for key, value in entry.items() if key not in ZOO_ONLY}
