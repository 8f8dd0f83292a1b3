"""
Settings of ContrastiveRL by name: the paper's, its code's and later recipes of the same line of work.

A preset is a dict of ``ContrastiveRL`` keyword arguments. ``with_preset`` combines presets with settings of your own,
merging their ``policy_kwargs`` instead of replacing them (``ContrastiveRL(..., **JAXGCRL, policy_kwargs=...)``
names ``policy_kwargs`` twice, which Python refuses)::

    model = ContrastiveRL("MultiInputPolicy", env, **with_preset(JAXGCRL, gamma=0.9, policy_kwargs={"net_arch": [512] * 3}))
"""

from typing import Any

from torch import nn

# Settings by name, for ContrastiveRL(..., **PAPER_TABLE_2): the paper's Table 2 (online, state-based; its
# actor trains on random goals only, with no entropy term), and the paper's code (contrastive/config.py,
# networks.py and lp_contrastive.py for state tasks). The shipped defaults differ where they measured better.
PAPER_TABLE_2: dict[str, Any] = {"random_goal_fraction": 1.0, "double_actor_batch": False, "ent_coef": 0.0}
PAPER_CODE: dict[str, Any] = {
    "random_goal_fraction": 0.5,
    "double_actor_batch": True,
    "ent_coef": 0.0,
    "policy_kwargs": {"actor_std": "softplus", "weight_init": "reference"},
}
# Later recipes of the same line of work, as their code sets them:
# - JaxGCRL's contrastive RL (Bortkiewicz et al. 2024, jaxgcrl/agents/crl/): forward InfoNCE with a logsumexp
#   penalty of 0.1, the energy -||phi - psi|| (its "norm"; "l2" here), swish (SiLU) towers, the actor on each
#   row's own future goal, and alpha learned towards -0.5 dim(a) from 1. Its default init (variance scaling
#   1/3, fan-in, uniform) is PyTorch's.
# - Stabilizing contrastive RL (Zheng et al. 2023, stable_contrastive_rl's train_eval_stable_contrastive_rl.py):
#   layer norm, the towers' output layers initialised at +-1e-12, 16-d representations, twin critics, 4 hidden
#   layers of 1024, and the actor on each row's own future goal, with the paper's binary NCE. Its code also
#   adds behaviour cloning (0.05) and image crops for its offline data; neither is part of this preset.
# - TD InfoNCE (Zheng et al. 2024, td_infonce/config.py, networks.py, learning.py): its loss with twin critics,
#   unit-norm 16-d representations (cosine logits at temperature 1: repr_norm, repr_norm_temp), 4 hidden layers of
#   512, the actor on random goals only (random_goals=1), no entropy term, and an actor learning rate of 5e-5
#   against the critic's 3e-4. Two of its details differ here: its random goals are the current states of other
#   episodes (its batches stack trajectories at one time step), here other rows' future goals; and its layers start
#   at VarianceScaling(1, fan_in, uniform), here PyTorch's. Its Fetch goal is the whole state (FetchStateGoal).
JAXGCRL: dict[str, Any] = {
    "loss": "cpc",
    "logsumexp_coef": 0.1,
    "ent_coef": "auto",
    "target_entropy": "auto_0.5",
    "random_goal_fraction": 0.0,
    "policy_kwargs": {"energy": "l2", "activation_fn": nn.SiLU},
}
# Goal-conditioned behaviour cloning, the paper's GCBC baseline (its code's use_gcbc): the actor clones the buffer's
# actions under each transition's own future goals; no critic is trained.
GCBC: dict[str, Any] = {"bc_coef": 1.0, "random_goal_fraction": 0.0, "double_actor_batch": False, "ent_coef": 0.0}
TD_INFONCE: dict[str, Any] = {
    "loss": "td_infonce",
    "actor_learning_rate": 5e-5,
    "random_goal_fraction": 1.0,
    "double_actor_batch": False,
    "ent_coef": 0.0,
    "policy_kwargs": {"normalize_repr": True, "repr_dim": 16, "n_critics": 2, "net_arch": [512] * 4},
}
STABLE_CRL: dict[str, Any] = {
    "loss": "nce",
    "random_goal_fraction": 0.0,
    "policy_kwargs": {"layer_norm": True, "final_layer_init": 1e-12, "repr_dim": 16, "n_critics": 2, "net_arch": [1024] * 4},
}


def with_preset(*presets: dict[str, Any], **settings: Any) -> dict[str, Any]:
    """
    :param presets: Presets (or any dicts of ``ContrastiveRL`` keyword arguments), later ones winning
    :param settings: Your own keyword arguments, which win over every preset
    :return: The keyword arguments, with the ``policy_kwargs`` of all of them merged key by key
    """
    merged: dict[str, Any] = {}
    for setting in (*presets, settings):
        policy_kwargs = {**merged.get("policy_kwargs", {}), **(setting.get("policy_kwargs") or {})}
        merged.update(setting)
        if policy_kwargs:
            merged["policy_kwargs"] = policy_kwargs
    return merged
