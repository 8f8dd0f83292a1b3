"""
The benchmark agents by name: an algorithm of ``benchmarks.hyperparams.ALGORITHMS`` (its yaml entry) and the
hyperparameters a job sets on top of it (``policy_kwargs`` merged into the yaml's by ``train_eval``).
"""

from typing import Any

import torch as th
from torch import nn

from sb3_contrastive.crl import CRITIC_LOSSES, JAXGCRL, STABLE_CRL, TD_INFONCE, with_preset
from sb3_contrastive.crl.losses import INFONCE_DIRECTIONS

# Table 2's random actor goals with SAC's clamped std and PyTorch's initialisation, without the paper code's details
# (explicit, so that the ablations mean the same whatever the shipped defaults are), and those details, each added
# alone, then all of them together (benchmarks/experiments/ablations.md).
PREVIOUS_DEFAULTS: dict[str, Any] = {
    "policy_kwargs": {"actor_std": "clamp", "weight_init": "torch"},
    "double_actor_batch": False,
    "random_goal_fraction": 1.0,
}
REFERENCE_DETAILS: dict[str, dict[str, Any]] = {
    "softplus_std": {"policy_kwargs": {"actor_std": "softplus"}},
    "reference_init": {"policy_kwargs": {"weight_init": "reference"}},
    "doubled_actor_batch": {"double_actor_batch": True, "random_goal_fraction": 0.5},
    # Only FetchReach's yaml entry learns alpha; every other state entry already has alpha = 0. A fixed alpha has no
    # target entropy: the entry's is set back to the default, which ContrastiveRL would otherwise refuse.
    "alpha0": {"ent_coef": 0.0, "target_entropy": "auto"},
}


# "contrastive_rl" (no overrides) is the shipped defaults: the best combination measured.
ABLATION_AGENTS: dict[str, dict[str, Any]] = {
    "contrastive_rl_previous": PREVIOUS_DEFAULTS,
    **{f"contrastive_rl_{name}": with_preset(PREVIOUS_DEFAULTS, detail) for name, detail in REFERENCE_DETAILS.items()},
    "contrastive_rl_reference": with_preset(PREVIOUS_DEFAULTS, *REFERENCE_DETAILS.values()),
}
# JAXGCRL's choices undone one at a time: which of them keeps the policy at the goal
# (benchmarks/experiments/reach_and_stay.md).
JAXGCRL_ABLATIONS: dict[str, dict[str, Any]] = {
    "dot": {"policy_kwargs": {"energy": "dot"}},
    "relu": {"policy_kwargs": {"activation_fn": nn.ReLU}},
    # The binary NCE has no logsumexp penalty, nor a fixed alpha a target entropy: both back to their defaults.
    "nce": {"loss": "nce", "logsumexp_coef": 0.01},
    "random_goals": {"random_goal_fraction": 0.5},
    "alpha0": {"ent_coef": 0.0, "target_entropy": "auto"},
}
# The package defaults (the paper's binary NCE, dot product, ReLU, alpha 0, half random actor goals), set in full so
# that they undo the JAXGCRL recipe of the reach entries.
PAPER_NCE: dict[str, Any] = {
    "loss": "nce",
    "logsumexp_coef": 0.01,
    "ent_coef": 0.0,
    "target_entropy": "auto",
    "random_goal_fraction": 0.5,
    "policy_kwargs": {"energy": "dot", "activation_fn": nn.ReLU},
}
# F.3's actor-loss goals: the share of random goals (the rest, each row's own future goal).
ACTOR_GOALS = {"future": 0.0, "mixture": 0.5, "random": 1.0}
# SAC + HER's strongest measured FetchPush setting (benchmarks/experiments/data_axis.md): 8 envs and 2 updates per
# 2 steps of each (1/8), rl-zoo's gamma 0.95 and lr 1e-3, on the yaml's [256, 256] and VecNormalize.
SAC_HER_8ENVS_UTD_1_8: dict[str, Any] = {
    "n_envs": 8,
    "train_freq": 2,
    "gradient_steps": 2,
    "gamma": 0.95,
    "learning_rate": 1e-3,
}
# The paper's binary NCE with JaxGCRL's -L2 energy alone, which keeps PointReach's policy at the goal
# (benchmarks/experiments/reach_and_stay.md).
NCE_L2 = with_preset(PAPER_NCE, {"policy_kwargs": {"energy": "l2"}})
# TD InfoNCE, a critic that bootstraps (it values the policy being learned, as SAC + HER's does), with the -L2 energy.
TD_INFONCE_L2 = with_preset(PAPER_NCE, {"loss": "td_infonce", "policy_kwargs": {"energy": "l2"}})
# Reach and stay, candidate causes beyond the critic's energy, each one change to a recipe: goals that
# command the target at rest (the env's declared velocities joined to the goal, zero in the commanded goal), and a
# shorter horizon (gamma 0.9: ~10 steps of a 50-step episode instead of nearly all of it; 0.8 and 0.7, ~5 and ~3
# steps, where 0.9 helped both -L2 recipes on ArmReach).
REACH_AND_STAY_CHANGES: dict[str, dict[str, Any]] = {
    "at_rest": {"env_wrapper": "sb3_contrastive.envs.state_goals.AtRestGoal"},
    **{f"gamma_{str(gamma).replace('.', '_')}": {"gamma": gamma} for gamma in (0.9, 0.8, 0.7)},
}
REACH_AND_STAY_RECIPES = {
    "contrastive_rl": {},
    "contrastive_rl_nce_l2": NCE_L2,
    "contrastive_rl_jaxgcrl": JAXGCRL,
    "contrastive_rl_td_infonce_l2": TD_INFONCE_L2,
}
# JAXGCRL's choices undone one at a time, and the -L2 energy alone (which keeps PointReach at the goal).
REACH_AND_STAY_ABLATIONS = (*(f"contrastive_rl_jaxgcrl_{name}" for name in JAXGCRL_ABLATIONS), "contrastive_rl_nce_l2")
# The -L2 NCE's best horizon on ArmReach (0.8) too, checked on the other reach tasks.
REACH_AND_STAY_SHORT_HORIZON = (
    "contrastive_rl_nce_l2_gamma_0_9",
    "contrastive_rl_jaxgcrl_gamma_0_9",
    "contrastive_rl_nce_l2_gamma_0_8",
)
# The data axis of the ladder: (envs, k) of an update-to-data ratio of 1/k: the FetchPush entry's (4, 2) (its
# fetch_push_60 runs had another machine; wall-clock points compare on one), the paper code's ratio (4 actors,
# samples_per_insert 256 at batch 256: one update per env step) and fewer updates; env steps of one rollout over all
# envs, as the entry collects them (4 envs x 16).
DATA_AXIS = ((4, 1), (4, 2), (4, 4), (4, 8), (8, 2), (8, 4), (8, 8))
ROLLOUT_STEPS = 64
# STABLE_CRL at each task's own width (its 4 x 1024 towers take ~60x the arithmetic of [64, 64] per update), and TD
# InfoNCE as its code sets it (sb3_contrastive.crl.TD_INFONCE) at each task's own width, on the package defaults and
# its code's gamma 0.99 (the reach entries' are JAXGCRL at 0.9).
STABLE_AT_TASK_WIDTH = {
    **STABLE_CRL,
    "logsumexp_coef": 0.01,  # the binary NCE has no logsumexp penalty: the reach entries' back to the default
    "policy_kwargs": {k: v for k, v in STABLE_CRL["policy_kwargs"].items() if k != "net_arch"},
}
TD_INFONCE_AT_TASK_WIDTH = with_preset(
    PAPER_NCE,
    {**TD_INFONCE, "policy_kwargs": {k: v for k, v in TD_INFONCE["policy_kwargs"].items() if k != "net_arch"}},
    {"gamma": 0.99},
)
# AdamW's decoupled weight decays tried against the critic's memorising its buffer on the FetchPush rung.
WEIGHT_DECAYS = (0.1, 1.0)
# The contrastive objectives besides the default's NCE (the model-based baseline's density is its own agent).
OTHER_CONTRASTIVE_LOSSES = [loss for loss in CRITIC_LOSSES if loss not in ("nce", "model_based")]
# A loss with no logsumexp penalty sets the entry's back to the default (the reach entries' InfoNCE has 0.1).
WITHOUT_LOGSUMEXP = {"logsumexp_coef": 0.01}
# Agent name -> (algorithm of benchmarks.hyperparams.ALGORITHMS, hyperparameter overrides); policy_kwargs
# overrides are merged into the yaml's (train_eval).
AGENTS: dict[str, tuple[str, dict[str, Any]]] = {
    "contrastive_rl": ("contrastive_rl", {}),
    **{
        f"contrastive_rl_{loss}": (
            "contrastive_rl",
            {"loss": loss, **({} if loss in INFONCE_DIRECTIONS else WITHOUT_LOGSUMEXP)},
        )
        for loss in OTHER_CONTRASTIVE_LOSSES
    },
    # The paper's model-based baseline: a mixture density of the future goal as the critic (not contrastive). A
    # density has no energy, and on vector goals sizes its output itself: the reach entries' -L2 energy and 16-d
    # representations back to the defaults.
    "model_based": (
        "contrastive_rl",
        {"loss": "model_based", **WITHOUT_LOGSUMEXP, "policy_kwargs": {"energy": "dot", "repr_dim": 64}},
    ),
    **{name: ("contrastive_rl", overrides) for name, overrides in ABLATION_AGENTS.items()},
    # The paper code's details with the goal the ids give (the object's position) instead of the yaml's env_wrapper.
    "contrastive_rl_reference_object_goal": (
        "contrastive_rl",
        with_preset(ABLATION_AGENTS["contrastive_rl_reference"], {"env_wrapper": None}),
    ),
    "sac_her": ("sac_her", {}),
    "td3_her": ("td3_her", {}),
    # The baselines at SAC + HER's best measured update-to-data ratio on FetchPush: 8 updates per 64 env steps (1/8)
    # instead of the yaml's 32 (1/2) (benchmarks/experiments/fetch_push_60.md).
    "sac_her_utd_1_8": ("sac_her", {"gradient_steps": 8}),
    "td3_her_utd_1_8": ("td3_her", {"gradient_steps": 8}),
    # rl-zoo's tuned FetchPush settings (TQC's entry in its tqc.yml and her.yml: gamma 0.95, lr 1e-3, tau 0.05) on
    # the yaml's [256, 256] networks and batch 256 (theirs, three 512-unit layers and batch 2048, take ~50x the
    # arithmetic per update), at 1/8.
    "sac_her_zoo_push_utd_1_8": ("sac_her", {"gamma": 0.95, "learning_rate": 1e-3, "tau": 0.05, "gradient_steps": 8}),
    "sac_her_8envs_utd_1_8": ("sac_her", SAC_HER_8ENVS_UTD_1_8),
    # SAC + HER with rl-zoo's FetchPush settings and the larger batch that stands in for HER's many workers
    # (DLR-RM/stable-baselines3#318), at the learning compute of ContrastiveRL's entry: 64 ms an update of batch 1024
    # at one thread (`python -m benchmarks.speed --her-costs`), one update per 8 env steps (8 ms per env step; the
    # entry's 10).
    "sac_her_batch_1024_utd_1_8": (
        "sac_her",
        {"batch_size": 1024, "gradient_steps": 8, "gamma": 0.95, "learning_rate": 1e-3, "tau": 0.05},
    ),
    # sb3-contrib's TQC + HER, rl-zoo's FetchPush agent, scaled down for a CPU (benchmarks/baselines/tqc_her_cpu.yml).
    "tqc_her_cpu": ("tqc_her_cpu", {}),
    # The same agent nearer the one-worker setting of OpenAI's HER baselines (baselines/her/experiment/config.py:
    # batch 256, three layers of 256, 40 updates per cycle of 2 episodes, 0.4 per env step): batch 256 and one update
    # per 2 env steps, 47 ms an update at one thread (23.5 ms per env step, 2.3x the learning compute of
    # ContrastiveRL's entry).
    "tqc_her_cpu_utd_1_2": ("tqc_her_cpu", {"batch_size": 256, "gradient_steps": 32}),
    # The same on the sawyer tasks: HER samples once every env has ended an episode, and 8 of 150 steps take 1,200.
    "sac_her_8envs_utd_1_8_sawyer": ("sac_her", {**SAC_HER_8ENVS_UTD_1_8, "learning_starts": 8 * 150}),
    # The contrastive-RL recipes that followed the paper (sb3_contrastive.crl.JAXGCRL and STABLE_CRL; TD InfoNCE's
    # loss is above, its recipe below).
    "contrastive_rl_jaxgcrl": ("contrastive_rl", JAXGCRL),
    **{
        f"contrastive_rl_jaxgcrl_{name}": ("contrastive_rl", with_preset(JAXGCRL, change))
        for name, change in JAXGCRL_ABLATIONS.items()
    },
    # The paper's binary NCE (the package defaults) with JaxGCRL's energy alone.
    "contrastive_rl_nce_l2": ("contrastive_rl", NCE_L2),
    "contrastive_rl_td_infonce_l2": ("contrastive_rl", TD_INFONCE_L2),
    **{
        f"{name}_{change_name}": ("contrastive_rl", with_preset(recipe, change))
        for name, recipe in REACH_AND_STAY_RECIPES.items()
        for change_name, change in REACH_AND_STAY_CHANGES.items()
    },
    # F.3 (Fig. 10): the actor loss's goals, each row's own future goal, a random goal, or either at even odds.
    **{
        f"contrastive_rl_actor_goals_{name}": (
            "contrastive_rl",
            with_preset(PAPER_NCE, {"random_goal_fraction": fraction, "double_actor_batch": False}),
        )
        for name, fraction in ACTOR_GOALS.items()
    },
    # Goal-conditioned behaviour cloning, the paper's GCBC baseline, online (sb3_contrastive.GCBC).
    "gcbc": ("gcbc", {}),
    "contrastive_rl_stable": ("contrastive_rl", STABLE_AT_TASK_WIDTH),
    "contrastive_rl_td_infonce_code": ("contrastive_rl", TD_INFONCE_AT_TASK_WIDTH),
    # Both with the shipped entry's actor goals (every row twice, with its own future goal and a random one, as the
    # paper code has it) instead of their own: both keep the dot-product energy, stay at the FetchPush floor where
    # the entry learns, and differ from it in the actor's goals (among other choices).
    **{
        f"{name}_doubled_actor_batch": (
            "contrastive_rl",
            with_preset(recipe, REFERENCE_DETAILS["doubled_actor_batch"]),
        )
        for name, recipe in (
            ("contrastive_rl_stable", STABLE_AT_TASK_WIDTH),
            ("contrastive_rl_td_infonce_code", TD_INFONCE_AT_TASK_WIDTH),
        )
    },
    # The critics that fail on push rank their training buffer's futures far above held-out ones' (a gap that
    # benchmarks/experiments/ladder_fetch_push.md traces to the pools of negatives): the shipped entry with decoupled
    # weight decay on every weight of the actor and the critic (AdamW, through SB3's optimizer_class), as a
    # regulariser against memorising. At the entry's learning rate of 3e-4,
    # AdamW's default of 0.01 would shrink a weight by 3e-6 of itself per update: these are 10 and 100 times that.
    **{
        f"contrastive_rl_weight_decay_{str(decay).replace('.', '_')}": (
            "contrastive_rl",
            {"policy_kwargs": {"optimizer_class": th.optim.AdamW, "optimizer_kwargs": {"weight_decay": decay, "fused": True}}},
        )
        for decay in WEIGHT_DECAYS
    },
    # The entry with batches of 16 transitions per episode (sb3_contrastive's transitions_per_episode), so that 15 of a
    # row's 255 negatives are its own episode's goals: the failing critics rank a row's future goal first little more
    # often than one that only tells episodes apart would (benchmarks.diagnose's episode chance). On the entry with
    # hold and layer norm it narrowed the seeds' spread but lost on their mean and left that ranking where it was
    # (benchmarks/experiments/push_hold.md).
    "contrastive_rl_16_per_episode": ("contrastive_rl", {"transitions_per_episode": 16}),
    # STABLE_CRL's choices one at a time on the entry, first its layer norm (after every hidden layer of every tower):
    # STABLE_CRL as a whole stays at the FetchPush floor, and this measures its choices apart on push.
    "contrastive_rl_layer_norm": ("contrastive_rl", {"policy_kwargs": {"layer_norm": True}}),
    # Push and hold, each one change from the FetchPush entry. The goal: the env's own (the block's
    # position alone), the paper's whole-state goal without the gripper's position and its offset to the block, or
    # with the gripper commanded behind the block's target, where a gripper that pushed it there stops (the paper's
    # commands the gripper onto the block's target).
    "contrastive_rl_block_goal": ("contrastive_rl", {"env_wrapper": None}),
    **{
        f"contrastive_rl_gripper_{gripper}_goal": (
            "contrastive_rl",
            {"env_wrapper": {"sb3_contrastive.envs.state_goals.FetchStateGoal": {"gripper": gripper}}},
        )
        for gripper in ("free", "behind")
    },
    # The paper's goal until the block is at its target, then the gripper commanded where it is (FetchStateGoal's
    # hold): the paper's gripper slots on the target make a gripper that got the block there push it on. The rung
    # that measured it, since shipped in the Fetch entries; and the FetchPush entry as it was before, with the paper's
    # goal. Both without the layer norm the FetchPush entry has since taken, as they ran.
    "contrastive_rl_hold_goal": (
        "contrastive_rl",
        {
            "env_wrapper": {"sb3_contrastive.envs.state_goals.FetchStateGoal": {"hold": True}},
            "policy_kwargs": {"layer_norm": False},
        },
    ),
    "contrastive_rl_paper_goal": (
        "contrastive_rl",
        {"env_wrapper": "sb3_contrastive.envs.state_goals.FetchStateGoal", "policy_kwargs": {"layer_norm": False}},
    ),
    # The hold goal with layer norm, the rung that measured what the FetchPush entry now ships: trained with the
    # paper's goal, layer norm's 250k model knocked the block off the table in 30 % of held-out episodes, the entry's
    # seed 1, gamma 0.9 and the overlapped loop in 60-70 % (benchmarks/experiments/push_hold.md).
    "contrastive_rl_hold_goal_layer_norm": (
        "contrastive_rl",
        {
            "env_wrapper": {"sb3_contrastive.envs.state_goals.FetchStateGoal": {"hold": True}},
            "policy_kwargs": {"layer_norm": True},
        },
    ),
    # FetchPush's winner on the sawyer state goals: hold (the hand and the gripper commanded where they are while the
    # object is at the goal, an option of the env) and layer norm in the towers.
    "contrastive_rl_sawyer_hold_goal_layer_norm": (
        "contrastive_rl",
        {"env_kwargs": {"hold": True}, "policy_kwargs": {"layer_norm": True}},
    ),
    # Deeper towers of the 1000-layer networks' kind (residual blocks, layer norm, SiLU), at the depth these cores
    # afford: 5 layers of 256 in 2 residual blocks of 2 cost 3.0x the entry's gradient step, 9 layers 5.9x (the
    # entry's [256, 256] with layer norm 1.07x; ratios measured side by side at one thread, beside other jobs).
    "contrastive_rl_residual_5x256": (
        "contrastive_rl",
        {"policy_kwargs": {"net_arch": [256] * 5, "residual_block_size": 2, "layer_norm": True, "activation_fn": nn.SiLU}},
    ),
    # The entry on the overlapped loops: its envs in worker processes, stepping while the learner trains (the actions
    # chosen before the training phase, as in an actor-learner split), with the entry's rollouts (the first env step
    # of 16 in flight: 1.34x alone at 2 torch threads) or one vectorised env step and 2 updates a rollout (the entry's
    # updates per env step, every env step in flight: 1.25x beside another run); their learning, checked against the
    # entry's curve (benchmarks/experiments/speed.md).
    "contrastive_rl_step_envs_while_training": (
        "contrastive_rl",
        {"step_envs_while_training": True, "vec_env_class": "subproc"},
    ),
    "contrastive_rl_overlapped_loop": (
        "contrastive_rl",
        {"step_envs_while_training": True, "vec_env_class": "subproc", "train_freq": 1, "gradient_steps": 2},
    ),
    # The data axis: the FetchPush entry's collection (64 env steps a rollout) over other numbers of envs and updates
    # per env step.
    **{
        f"contrastive_rl_{n_envs}envs_utd_1_{k}": (
            "contrastive_rl",
            {"n_envs": n_envs, "train_freq": ROLLOUT_STEPS // n_envs, "gradient_steps": ROLLOUT_STEPS // k},
        )
        for n_envs, k in DATA_AXIS
    },
}
