"""
Benchmark suites: (task, agent, seed) jobs, each an independent ``benchmarks.train_eval`` process with its
own log folder, fanned out on this machine or a cluster, then aggregated into a table and curve plots.

    python -m benchmarks.suite quick [--seeds 0 1 2] [--workers 2]            # about 30 min on 2 cores
    python -m benchmarks.suite paper --launcher submitit --slurm-partition cpu  # 1M steps, 5 seeds: a cluster
    python -m benchmarks.suite objectives                                     # every critic objective
    python -m benchmarks.suite ablations                                      # the paper code's details
    python -m benchmarks.suite fetch_push                                     # push: equal wall-clock
    python -m benchmarks.suite fetch_push_60                                  # push: 60 minutes a run
    python -m benchmarks.suite goal_dimension --workers 1                     # F.2: goal dims, model-based
    python -m benchmarks.suite ladder --tasks FetchReach-v4 --agents gcbc     # some of a suite's jobs
    python -m benchmarks.suite quick --report                                 # only aggregate what has run
    python -m benchmarks.suite image_maze --session-minutes 140 --results ~/sb3c-runs/image_maze  # over sessions

Jobs write ``benchmarks/results/<suite>/<env>/<agent>/seed_<seed>`` (SB3 CSV and tensorboard logs,
deterministic evaluations, ``summary.json``); a job whose run has ended is not run again. With
``--session-minutes M`` each job trains M minutes in this launch; a job stopped there (or killed) goes on
from its last checkpoint at the next launch of the same command (tasks with ``checkpoint_freq``).
``--launcher local`` runs ``--workers`` jobs at once (one torch thread each); ``ray`` submits them to a
Ray cluster (``--ray-address``, or a local one); ``submitit`` to Slurm (or to local processes where
there is no Slurm). Workers must see this repository at the same path (a shared file system).
The report is ``table.md`` (final success mean +- std over seeds, steps, wall time, command, machine, and
where ``benchmarks.zero_action`` has written a seed's floor, the success over it) and ``curves_<env>.png``
(success over training, mean +- std over seeds) in the suite's folder.
"""

import argparse
import itertools
import json
import os
import subprocess
import sys
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch as th
from torch import nn

from sb3_contrastive.common.checkpoints import latest_checkpoint
from sb3_contrastive.crl import CRITIC_LOSSES, JAXGCRL, STABLE_CRL, TD_INFONCE, with_preset

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
# The defaults before the paper code's details were measured (explicit, so that the ablations mean the same
# whatever the shipped defaults are), and those details, each added alone, then all of them together.
PREVIOUS_DEFAULTS: dict[str, Any] = {
    "policy_kwargs": {"actor_std": "clamp", "weight_init": "torch"},
    "double_actor_batch": False,
    "random_goal_fraction": 1.0,
}
REFERENCE_DETAILS: dict[str, dict[str, Any]] = {
    "softplus_std": {"policy_kwargs": {"actor_std": "softplus"}},
    "reference_init": {"policy_kwargs": {"weight_init": "reference"}},
    "doubled_actor_batch": {"double_actor_batch": True, "random_goal_fraction": 0.5},
    # Only FetchReach's yaml entry learns alpha; every other state entry already has alpha = 0.
    "alpha0": {"ent_coef": 0.0},
}


# "contrastive_rl" (no overrides) is the shipped defaults: the best combination measured.
ABLATION_AGENTS: dict[str, dict[str, Any]] = {
    "contrastive_rl_previous": PREVIOUS_DEFAULTS,
    **{f"contrastive_rl_{name}": with_preset(PREVIOUS_DEFAULTS, detail) for name, detail in REFERENCE_DETAILS.items()},
    "contrastive_rl_reference": with_preset(PREVIOUS_DEFAULTS, *REFERENCE_DETAILS.values()),
}
# JAXGCRL's choices undone one at a time: which of them keeps the policy at the goal (benchmarks/RESULTS.md, "reach
# and stay").
JAXGCRL_ABLATIONS: dict[str, dict[str, Any]] = {
    "dot": {"policy_kwargs": {"energy": "dot"}},
    "relu": {"policy_kwargs": {"activation_fn": nn.ReLU}},
    "nce": {"loss": "nce"},
    "random_goals": {"random_goal_fraction": 0.5},
    "alpha0": {"ent_coef": 0.0},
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
# SAC + HER's strongest measured FetchPush setting (issue probes: 0.30 / 0.10 / 0.02 at 300k steps): 8 envs and
# 2 updates per 2 steps of each (1/8), rl-zoo's gamma 0.95 and lr 1e-3, on the yaml's [256, 256] and VecNormalize.
SAC_HER_8ENVS_UTD_1_8: dict[str, Any] = {
    "n_envs": 8,
    "train_freq": 2,
    "gradient_steps": 2,
    "gamma": 0.95,
    "learning_rate": 1e-3,
}
# The paper's binary NCE with JaxGCRL's -L2 energy alone (the reach-and-stay fix measured on PointReach).
NCE_L2 = with_preset(PAPER_NCE, {"policy_kwargs": {"energy": "l2"}})
# TD InfoNCE, a critic that bootstraps (it values the policy being learned, as SAC + HER's does), with the -L2 energy.
TD_INFONCE_L2 = with_preset(PAPER_NCE, {"loss": "td_infonce", "policy_kwargs": {"energy": "l2"}})
# Reach and stay, the candidate causes beyond the critic's energy, each one change to a recipe: goals that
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
# JAXGCRL's choices undone one at a time, and the -L2 energy alone (PointReach's fix).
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
# Agent name -> (algorithm of benchmarks.hyperparams.ALGORITHMS, hyperparameter overrides); policy_kwargs
# overrides are merged into the yaml's (train_eval).
AGENTS: dict[str, tuple[str, dict[str, Any]]] = {
    "contrastive_rl": ("contrastive_rl", {}),
    **{f"contrastive_rl_{loss}": ("contrastive_rl", {"loss": loss}) for loss in OTHER_CONTRASTIVE_LOSSES},
    # The paper's model-based baseline: a mixture density of the future goal as the critic (not contrastive).
    "model_based": ("contrastive_rl", {"loss": "model_based"}),
    **{name: ("contrastive_rl", overrides) for name, overrides in ABLATION_AGENTS.items()},
    # The paper code's details with the goal the ids give (the object's position) instead of the yaml's env_wrapper.
    "contrastive_rl_reference_object_goal": (
        "contrastive_rl",
        with_preset(ABLATION_AGENTS["contrastive_rl_reference"], {"env_wrapper": None}),
    ),
    "sac_her": ("sac_her", {}),
    "td3_her": ("td3_her", {}),
    # The baselines at the update-to-data ratio that did best in the hard-task issue's FetchPush probe:
    # 8 updates per 64 env steps (1/8) instead of the yaml's 32 (1/2).
    "sac_her_utd_1_8": ("sac_her", {"gradient_steps": 8}),
    "td3_her_utd_1_8": ("td3_her", {"gradient_steps": 8}),
    # rl-zoo's tuned FetchPush settings (TQC's entry in its tqc.yml and her.yml: gamma 0.95, lr 1e-3, tau 0.05) on
    # the yaml's [256, 256] networks and batch 256 (theirs, three 512-unit layers and batch 2048, take ~50x the
    # arithmetic per update), at 1/8.
    "sac_her_zoo_push_utd_1_8": ("sac_her", {"gamma": 0.95, "learning_rate": 1e-3, "tau": 0.05, "gradient_steps": 8}),
    "sac_her_8envs_utd_1_8": ("sac_her", SAC_HER_8ENVS_UTD_1_8),
    # SAC + HER with rl-zoo's FetchPush settings and the larger batch that stands in for HER's many workers
    # (DLR-RM/stable-baselines3#318), at the learning compute of ContrastiveRL's entry: 67 ms an update of batch 1024
    # at one thread, one update per 8 env steps (8.4 ms per env step; the entry's 10).
    "sac_her_batch_1024_utd_1_8": (
        "sac_her",
        {"batch_size": 1024, "gradient_steps": 8, "gamma": 0.95, "learning_rate": 1e-3, "tau": 0.05},
    ),
    # sb3-contrib's TQC + HER, rl-zoo's FetchPush agent, scaled down for a CPU (benchmarks/baselines/tqc_her_cpu.yml).
    "tqc_her_cpu": ("tqc_her_cpu", {}),
    # The same on the sawyer tasks: HER samples once every env has ended an episode, and 8 of 150 steps take 1,200.
    "sac_her_8envs_utd_1_8_sawyer": ("sac_her", {**SAC_HER_8ENVS_UTD_1_8, "learning_starts": 8 * 150}),
    # The later contrastive-RL recipes (sb3_contrastive.crl.JAXGCRL and STABLE_CRL; TD InfoNCE's loss is above, its
    # recipe below).
    "contrastive_rl_jaxgcrl": ("contrastive_rl", JAXGCRL),
    **{
        f"contrastive_rl_jaxgcrl_{name}": ("contrastive_rl", with_preset(JAXGCRL, change))
        for name, change in JAXGCRL_ABLATIONS.items()
    },
    # The paper's binary NCE as the reach entries held it before they took JAXGCRL, with JaxGCRL's energy alone.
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
    # The critics that fail on push rank their training buffer's futures far above held-out ones', read at first as
    # memorising (benchmarks/RESULTS.md, "The FetchPush rung"; later read as the pools of negatives): the shipped
    # entry with decoupled weight decay on every weight of the actor and the critic (AdamW, through SB3's
    # optimizer_class), as a regulariser. At the entry's learning rate of 3e-4,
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
    # often than one that only tells episodes apart would (benchmarks.diagnose's episode chance).
    "contrastive_rl_16_per_episode": ("contrastive_rl", {"transitions_per_episode": 16}),
    # STABLE_CRL's choices one at a time on the entry, first its layer norm (after every hidden layer of every tower):
    # STABLE_CRL as a whole stays at the FetchPush floor, and its choices were never measured apart on push.
    "contrastive_rl_layer_norm": ("contrastive_rl", {"policy_kwargs": {"layer_norm": True}}),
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


@dataclass(frozen=True)
class Task:
    """
    :param steps: Env steps of each run
    :param eval_freq: Env steps between two evaluations
    :param eval_episodes: Deterministic episodes per evaluation
    :param overrides: Hyperparameters set for every agent on this task (e.g. a shorter warm-up)
    :param seeds: Seeds of this task (default: the suite's)
    :param agents: Agents of this task (default: the suite's)
    :param max_minutes: Wall-clock budget of each run (it stops there if ``steps`` are not reached first)
    :param checkpoint_freq: Env steps between two resumable checkpoints (None: none), for runs longer than a session
    :param milestones: Env steps at which the report tabulates each agent's evaluation (none: no such table)
    """

    steps: int
    eval_freq: int
    eval_episodes: int = 50
    overrides: dict[str, Any] = field(default_factory=dict)
    seeds: tuple[int, ...] | None = None
    agents: tuple[str, ...] | None = None
    max_minutes: float | None = None
    checkpoint_freq: int | None = None
    milestones: tuple[int, ...] = ()


@dataclass(frozen=True)
class Suite:
    """
    :param tasks: Env id -> its budget
    :param agents: Names of ``AGENTS``
    :param seeds: Seeds of every (task, agent)
    :param distance_figure: Whether the report also draws ``final_distance.png``: each agent's final distance to the
        goal (its final model's evaluation) across the tasks, in their order (a sweep such as F.2's goal dimensions)
    """

    tasks: dict[str, Task]
    agents: list[str]
    seeds: list[int]
    distance_figure: bool = False


QUICK_WARMUP = {"learning_starts": 1_000}
IMAGE_MAZE_UPDATES = {"train_freq": 64, "gradient_steps": 16, "learning_starts": 10_000}
# The paper's budget, 1M env steps, evaluated and checkpointed every 25k, tabulated at five milestones.
PAPER_BUDGET = Task(1_000_000, 25_000, checkpoint_freq=25_000, milestones=(100_000, 250_000, 500_000, 750_000, 1_000_000))
SUITES = {
    # About 30 minutes on 2 CPU cores: short budgets, 1,000 random steps instead of 10,000.
    "quick": Suite(
        tasks={
            "FetchReach-v4": Task(
                8_000, 1_000, eval_episodes=30, agents=(*ABLATION_AGENTS, "contrastive_rl", "sac_her", "td3_her")
            ),
            "sb3_contrastive/PointSpiral11x11-v0": Task(15_000, 2_500, eval_episodes=30, overrides=QUICK_WARMUP),
            "sb3_contrastive/PointNineRooms-v0": Task(15_000, 2_500, eval_episodes=30, overrides=QUICK_WARMUP),
        },
        agents=["contrastive_rl", "sac_her", "td3_her"],
        seeds=[0, 1, 2],
    ),
    # The paper's tasks at 1M steps (5 seeds): for a cluster. TD3 + HER runs on the state tasks only (its yaml has
    # no image entries); SAC + HER on every task, image goals relabelled through the image envs' compute_reward.
    "paper": Suite(
        tasks={
            **{
                env_id: Task(1_000_000, 10_000)
                for env_id in [
                    "FetchReach-v4",
                    "FetchPush-v4",
                    "sb3_contrastive/SawyerPush-v0",
                    "sb3_contrastive/SawyerBin-v0",
                    "sb3_contrastive/AntUMaze-v0",
                ]
            },
            **{
                env_id: Task(1_000_000, 10_000, agents=("contrastive_rl", "contrastive_rl_cpc", "sac_her"))
                for env_id in [
                    "sb3_contrastive/FetchReachImage-v0",
                    "sb3_contrastive/FetchPushImage-v0",
                    "sb3_contrastive/SawyerPushImage-v0",
                    "sb3_contrastive/SawyerBinImage-v0",
                    "sb3_contrastive/PointSpiral11x11Image-v0",
                ]
            },
        },
        agents=["contrastive_rl", "contrastive_rl_cpc", "sac_her", "td3_her"],
        seeds=[0, 1, 2, 3, 4],
    ),
    # Every critic objective, same budget (benchmarks/RESULTS.md, "objectives").
    "objectives": Suite(
        tasks={
            "FetchReach-v4": Task(20_000, 2_500),
            "FetchPush-v4": Task(20_000, 2_500),
            "sb3_contrastive/PointSpiral11x11-v0": Task(30_000, 2_500, seeds=(0, 1)),
        },
        agents=["contrastive_rl", *(f"contrastive_rl_{loss}" for loss in OTHER_CONTRASTIVE_LOSSES)],
        seeds=[0],
    ),
    # The paper code's details, one at a time and together, on the fast rungs (benchmarks/RESULTS.md, "ablations").
    "ablations": Suite(
        tasks={
            "sb3_contrastive/PointReach-v0": Task(10_000, 1_000, eval_episodes=30),
            "FetchReach-v4": Task(
                8_000, 1_000, eval_episodes=30, agents=(*ABLATION_AGENTS, "contrastive_rl", "sac_her", "td3_her")
            ),
            # The mazes: the first defaults against the shipped ones (the baselines ran in the quick suite).
            **{
                env_id: Task(
                    15_000,
                    2_500,
                    eval_episodes=30,
                    overrides=QUICK_WARMUP,
                    agents=("contrastive_rl_previous", "contrastive_rl"),
                )
                for env_id in ["sb3_contrastive/PointSpiral11x11-v0", "sb3_contrastive/PointNineRooms-v0"]
            },
        },
        agents=[
            *(name for name in ABLATION_AGENTS if name != "contrastive_rl_alpha0"),
            "contrastive_rl",
            "sac_her",
            "td3_her",
        ],
        seeds=[0, 1, 2],
    ),
    # FetchPush at equal wall-clock (30 minutes a run, two runs side by side): the goal and the paper code's
    # details (benchmarks/RESULTS.md, "FetchPush"), and the baselines, each with its yaml entry.
    "fetch_push": Suite(
        tasks={"FetchPush-v4": Task(2_000_000, 10_000, max_minutes=30)},
        agents=[
            "contrastive_rl",
            "contrastive_rl_previous",
            "contrastive_rl_reference",
            "contrastive_rl_reference_object_goal",
            "sac_her",
            "td3_her",
        ],
        seeds=[0],
    ),
    # The paper's other hard state tasks at equal wall-clock (25 minutes a run, two runs side by side), each agent
    # with its yaml entry (benchmarks/RESULTS.md, "Sawyer and ant").
    "hard_tasks": Suite(
        tasks={
            "sb3_contrastive/SawyerPush-v0": Task(2_000_000, 10_000, max_minutes=25),
            "sb3_contrastive/SawyerBin-v0": Task(2_000_000, 10_000, max_minutes=25),
            # 700-step episodes: 50 evaluation episodes are 35,000 env steps.
            "sb3_contrastive/AntUMaze-v0": Task(2_000_000, 25_000, max_minutes=25),
            # The paper code's 7-d goals (hand, gripper, object), which lifted FetchPush above its floor.
            "sb3_contrastive/SawyerPushStateGoal-v0": Task(2_000_000, 10_000, max_minutes=30, agents=("contrastive_rl",)),
            "sb3_contrastive/SawyerBinStateGoal-v0": Task(2_000_000, 10_000, max_minutes=40, agents=("contrastive_rl",)),
        },
        # The paper's other two agents (the model-based baseline and online GCBC) joined later, at the same budget.
        agents=["contrastive_rl", "sac_her", "td3_her", "model_based", "gcbc"],
        seeds=[0, 1],
    ),
    # FetchPush at the full budget (60 minutes a run, two side by side): ContrastiveRL's shipped entry
    # against SAC + HER and TD3 + HER at their better update-to-data ratio (benchmarks/RESULTS.md, "FetchPush in
    # 60 minutes"), and the paper's other two agents (the model-based baseline and online GCBC, run later).
    "fetch_push_60": Suite(
        tasks={"FetchPush-v4": Task(4_000_000, 10_000, max_minutes=60)},
        agents=["contrastive_rl", "sac_her_utd_1_8", "sac_her_zoo_push_utd_1_8", "td3_her_utd_1_8", "model_based", "gcbc"],
        seeds=[0, 1, 2],
    ),
    # The paper's image maze against its state twin (benchmarks/RESULTS.md, "The image maze"): ContrastiveRL's image
    # entry and SAC + HER's, 140 minutes a run, two side by side, checkpointed for runs that span working periods
    # (sparsely: a checkpoint of SAC's 100k-transition image buffer is 7.4 GB, written inside the wall-clock budget).
    # Both at 16 updates per 64 env steps instead of Table 2's 64 (a CNN update is ~0.36 s here: 4x the env steps for
    # the same updates), after Table 2's 10,000 random steps. The state twin runs the same schedule on its own entries.
    "image_maze": Suite(
        tasks={
            "sb3_contrastive/PointSpiral11x11Image-v0": Task(
                1_000_000, 10_000, eval_episodes=30, max_minutes=140, checkpoint_freq=50_000, overrides=IMAGE_MAZE_UPDATES
            ),
            "sb3_contrastive/PointSpiral11x11-v0": Task(100_000, 10_000, eval_episodes=30, overrides=IMAGE_MAZE_UPDATES),
        },
        agents=["contrastive_rl", "sac_her"],
        seeds=[0, 1],
    ),
    # The paper's budget, 1M env steps, over several working periods (each job checkpoints every evaluation and
    # goes on with `train_eval --resume`; benchmarks/RESULTS.md, "FetchPush at 1M env steps").
    "fetch_push_1m": Suite(
        tasks={"FetchPush-v4": PAPER_BUDGET},
        agents=["contrastive_rl", "sac_her_8envs_utd_1_8"],
        seeds=[0],
    ),
    # SB3's HER agents as SB3's maintainers configure them (observations normalised, rewards not) beside the
    # entry, at the paper's budget on two seeds: SAC at its strongest CPU setting and rl-zoo's TQC scaled for a CPU.
    "her_baselines": Suite(
        tasks={"FetchPush-v4": PAPER_BUDGET},
        agents=["contrastive_rl", "sac_her_batch_1024_utd_1_8", "tqc_her_cpu"],
        seeds=[0, 1],
    ),
    # The same protocol on sawyer push with the paper code's 7-d goal, through its yaml entry.
    "sawyer_push_1m": Suite(
        tasks={"sb3_contrastive/SawyerPushStateGoal-v0": PAPER_BUDGET},
        agents=["contrastive_rl", "sac_her_8envs_utd_1_8_sawyer"],
        seeds=[0],
    ),
    # F.2 (Fig. 9): contrastive RL against the model-based baseline on sawyer push, the 7-d goal's first 1, 3, 5 and 7
    # entries, by the final distance to the whole goal. The paper does not give F.2's budget (its runs are 1M env steps);
    # 20k steps with 1,000 random ones fit a working period.
    "goal_dimension": Suite(
        tasks={
            f"sb3_contrastive/SawyerPush{ids}-v0": Task(20_000, 5_000, eval_episodes=20, overrides=QUICK_WARMUP)
            for ids in ("GoalDims1", "GoalDims3", "GoalDims5", "GoalDims7")
        },
        agents=["contrastive_rl", "model_based"],
        seeds=[0, 1],
        distance_figure=True,
    ),
    # F.3 (Fig. 10): goals for the actor loss from future states, random states, or both, on the paper's NCE.
    "actor_goals": Suite(
        tasks={
            "sb3_contrastive/PointReach-v0": Task(10_000, 1_000, eval_episodes=30),
            "FetchReach-v4": Task(8_000, 1_000, eval_episodes=30),
        },
        agents=[f"contrastive_rl_actor_goals_{name}" for name in ACTOR_GOALS],
        seeds=[0, 1],
    ),
    # Learning per env step (benchmarks/RESULTS.md, "Learning per env step"): the yaml entries, TD InfoNCE and the
    # later recipes, with SAC + HER (rl-zoo's reach entry) as the reference on every rung. The committed
    # contrastive_rl rows ran the entries of before 2026-12-18, the paper's binary NCE; the entries now hold JAXGCRL,
    # and since 2026-12-19 the reach entries' gamma 0.9 (reach_and_stay).
    "ladder": Suite(
        tasks={
            "sb3_contrastive/PointReach-v0": Task(10_000, 1_000, eval_episodes=30),
            "FetchReach-v4": Task(8_000, 1_000, eval_episodes=30),
            # The push rung: the best two of the reach rungs and the reach-and-stay fix, on the shipped entry's envs,
            # goal and UTD, and the shipped entry at the paper code's one update per env step (learning per env step
            # is this rung's axis). The shipped entry's own runs at this protocol are fetch_push_60's (evaluated every
            # 10k). TD InfoNCE's recipe, level with STABLE_CRL over the reach rungs, joined later: its paper
            # reports online gains on Fetch push among others. Then both with the entry's actor goals, and the entry
            # with weight decay, with batches that hold 16 transitions per episode, and with layer norm.
            "FetchPush-v4": Task(
                150_000,
                10_000,
                checkpoint_freq=25_000,
                agents=(
                    "contrastive_rl_jaxgcrl",
                    "contrastive_rl_stable",
                    "contrastive_rl_td_infonce_code",
                    "contrastive_rl_stable_doubled_actor_batch",
                    "contrastive_rl_td_infonce_code_doubled_actor_batch",
                    "contrastive_rl_nce_l2",
                    "contrastive_rl_4envs_utd_1_1",
                    *(f"contrastive_rl_weight_decay_{str(decay).replace('.', '_')}" for decay in WEIGHT_DECAYS),
                    "contrastive_rl_16_per_episode",
                    "contrastive_rl_layer_norm",
                ),
            ),
            # The sawyer rung, on the paper code's 7-d goal: the push rung's winner (the shipped entry), the reach
            # rungs' (JAXGCRL) and SAC + HER's sawyer setting. The shipped entry's 1M run was at 0.00 at 100k.
            "sb3_contrastive/SawyerPushStateGoal-v0": Task(
                100_000,
                10_000,
                checkpoint_freq=25_000,
                seeds=(0, 1),
                agents=("contrastive_rl", "contrastive_rl_jaxgcrl", "sac_her_8envs_utd_1_8_sawyer"),
            ),
        },
        agents=[
            "contrastive_rl",
            "contrastive_rl_td_infonce",
            "contrastive_rl_td_infonce_code",
            "contrastive_rl_jaxgcrl",
            "contrastive_rl_stable",
            "sac_her",
            # The paper's other agents, on the reach rungs only.
            "model_based",
            "gcbc",
        ],
        seeds=[0, 1, 2],
    ),
    # The ladder's data axis (benchmarks/RESULTS.md, "Learning per env step"): the FetchPush entry at other numbers of
    # envs and updates per env step, at fetch_push_60's protocol (60 minutes a run, two side by side), whose
    # contrastive_rl runs are its (4 envs, 1/2) point on another machine.
    "data_axis": Suite(
        tasks={"FetchPush-v4": Task(4_000_000, 10_000, max_minutes=60)},
        agents=[f"contrastive_rl_{n_envs}envs_utd_1_{k}" for n_envs, k in DATA_AXIS],
        seeds=[0, 1],
    ),
    # JAXGCRL stays at the goal on PointReach where the defaults drift off it: its choices undone one at a time
    # (the full recipe's runs are the ladder's). The committed PointReach and FetchReach rows ran at gamma 0.99; the
    # two yaml entries took gamma 0.9 after them (so there the *_gamma_0_9 agents are now the entries' gamma).
    # On ArmReach, a reaching task of our own (torque control: staying takes braking), the fix measured on PointReach
    # (the -L2 energy) against the paper's NCE, the full JAXGCRL recipe and SAC + HER, at the 15k env steps.
    "reach_and_stay": Suite(
        tasks={
            "sb3_contrastive/PointReach-v0": Task(
                10_000, 1_000, eval_episodes=30, agents=(*REACH_AND_STAY_ABLATIONS, *REACH_AND_STAY_SHORT_HORIZON)
            ),
            # The shorter horizon, which lifted both -L2 recipes on ArmReach, on the other two reach tasks: FetchReach
            # at the ladder's rung (its JAXGCRL rows are the ladder's; the -L2 energy had none).
            "FetchReach-v4": Task(
                8_000, 1_000, eval_episodes=30, agents=("contrastive_rl_nce_l2", *REACH_AND_STAY_SHORT_HORIZON)
            ),
            "sb3_contrastive/ArmReach-v0": Task(
                15_000,
                1_000,
                eval_episodes=30,
                agents=(
                    *(
                        f"{name}{change}"
                        for name in REACH_AND_STAY_RECIPES
                        for change in ("", *(f"_{change}" for change in REACH_AND_STAY_CHANGES))
                    ),
                    "sac_her",
                ),
            ),
        },
        agents=list(REACH_AND_STAY_ABLATIONS),
        seeds=[0, 1],
    ),
}


@dataclass(frozen=True)
class Job:
    """
    One (task, agent, seed) run of a suite.

    :param session_minutes: Training minutes of this launch of the job (None: until the run ends); a job stopped
        there is checkpointed and the next launch goes on from it (``train_eval --session-minutes``)
    """

    env_id: str
    agent: str
    seed: int
    task: Task
    out: Path
    session_minutes: float | None = None

    def command(self) -> list[str]:
        """:return: The command that goes on from the job's last checkpoint where it has one, else starts it"""
        session = ["--session-minutes", str(self.session_minutes)] if self.session_minutes else []
        if latest_checkpoint(self.out / "checkpoints") is not None:
            return [sys.executable, "-m", "benchmarks.train_eval", "--resume", _from_root(self.out), *session]
        algo, overrides = AGENTS[self.agent]
        settings = [f"{key}={_python_source(value)}" for key, value in {**self.task.overrides, **overrides}.items()]
        return [
            sys.executable, "-m", "benchmarks.train_eval", "--env", self.env_id, "--algo", algo, "--seed", str(self.seed),
            "--steps", str(self.task.steps), "--eval-freq", str(self.task.eval_freq),
            "--eval-episodes", str(self.task.eval_episodes), "--out", _from_root(self.out),
            *(["--max-minutes", str(self.task.max_minutes)] if self.task.max_minutes else []),
            *(["--checkpoint-freq", str(self.task.checkpoint_freq)] if self.task.checkpoint_freq else []), *session,
            "--set", *settings,
        ]  # fmt: skip

    def complete(self) -> bool:
        """:return: Whether the run has ended (a summary that no ``--session-minutes`` stop left resumable)"""
        summary = self.out / "summary.json"
        # Summaries from before train_eval recorded "complete" are of runs that ended.
        return summary.exists() and json.loads(summary.read_text()).get("complete", True)


def _python_source(value: Any) -> str:
    """
    :return: ``value`` as the source that ``train_eval --set`` reads back (torch activations as ``nn.<Name>``,
        optimizers as ``th.optim.<Name>``)
    """
    if isinstance(value, type) and getattr(nn, value.__name__, None) is value:
        return f"nn.{value.__name__}"
    if isinstance(value, type) and getattr(th.optim, value.__name__, None) is value:
        return f"th.optim.{value.__name__}"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{key!r}: {_python_source(item)}" for key, item in value.items()) + "}"
    return repr(value)


def _from_root(path: Path) -> str:
    """:return: ``path`` relative to the repository root where it lies inside it (jobs run from there)"""
    return str(path.relative_to(ROOT)) if path.is_absolute() and path.is_relative_to(ROOT) else str(path)


def suite_jobs(
    suite: Suite, results: Path, seeds: Iterable[int] | None = None, session_minutes: float | None = None
) -> list[Job]:
    """
    :param suite: The suite
    :param results: Folder of its runs
    :param seeds: Seeds of every task (default: each task's, else the suite's)
    :param session_minutes: Training minutes of each job in this launch (None: until its run ends)
    :return: The suite's jobs
    """
    return [
        Job(env_id, agent, seed, task, results / env_id.replace("/", "_") / agent / f"seed_{seed}", session_minutes)
        for env_id, task in suite.tasks.items()
        for seed in (seeds or task.seeds or suite.seeds)
        for agent in (task.agents or suite.agents)
    ]


def run_job(job: Job) -> Path:
    """Run one job in its own process (one torch thread), unless its run has ended; return its folder."""
    if not job.complete():
        job.out.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        with open(job.out / "stdout.log", "a") as log:  # a resumed job's log goes on
            subprocess.run(job.command(), check=True, env=env, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    return job.out


def launch(
    jobs: list[Job],
    launcher: str = "local",
    workers: int = 2,
    ray_address: str | None = None,
    slurm: dict[str, Any] | None = None,
    submitit_folder: Path = RESULTS / "submitit",
) -> None:
    """
    :param jobs: Jobs to run
    :param launcher: ``local`` (a pool of ``workers`` processes), ``ray`` or ``submitit``
    :param workers: Jobs run at once by the local launcher
    :param ray_address: Address of a running Ray cluster (None: start a local one)
    :param slurm: ``submitit`` executor parameters (``slurm_partition``, ``timeout_min``, ...)
    :param submitit_folder: Where submitit keeps its job logs
    """
    if launcher == "local":
        with ThreadPoolExecutor(workers) as pool:
            for out in pool.map(run_job, jobs):
                print(f"done: {out}", flush=True)
    elif launcher == "ray":
        import ray

        if not ray.is_initialized():
            ray.init(address=ray_address)
        remote_job = ray.remote(num_cpus=1)(run_job)
        for out in ray.get([remote_job.remote(job) for job in jobs]):
            print(f"done: {out}", flush=True)
    elif launcher == "submitit":
        import submitit

        executor = submitit.AutoExecutor(folder=submitit_folder)
        executor.update_parameters(**{"cpus_per_task": 1, "timeout_min": 24 * 60, **(slurm or {})})
        for future in executor.map_array(run_job, jobs):
            print(f"done: {future.result()}", flush=True)
    else:
        raise ValueError(f"Unknown launcher {launcher!r}: use local, ray or submitit.")


def _mean_std(values: list[float]) -> str:
    return f"{np.mean(values):.2f} ± {np.std(values):.2f}" if len(values) > 1 else f"{values[0]:.2f}"


def _steps_to(summaries: list[dict[str, Any]], level: float) -> str:
    """:return: Mean over seeds of the first evaluation's env steps at ``level`` any-step success ("-" if one never does)"""
    first = [
        next((t for t, success in zip(s["curve_timesteps"], s["curve_success_any"], strict=True) if success >= level), None)
        for s in summaries
    ]
    if None in first:
        return f"- ({sum(t is not None for t in first)} of {len(first)} seeds)"
    return f"{np.mean(first):.0f}"


def _steps_range(summaries: list[dict[str, Any]]) -> str:
    """:return: The runs' env steps, or their range where a wall-clock budget stopped them at different steps"""
    steps = sorted(s["steps"] for s in summaries)
    return str(steps[0]) if steps[0] == steps[-1] else f"{steps[0]}-{steps[-1]}"


def floor_file(results: Path, env_id: str, seed: int | str) -> Path:
    """
    :param seed: The runs' seed (``"*"``: a pattern for every seed's)
    :return: Where ``benchmarks.zero_action``'s output goes: the never-moving policy's success on a seed's evaluation episodes
    """
    return results / f"zero_action_{env_id.replace('/', '_')}_seed_{seed}.json"


def _over_floor(summaries: list[dict[str, Any]], floors: dict[int, list[float]], n: int = 5) -> str:
    """
    :return: Mean over seeds of the any-step success minus the zero-action floor on the same episodes, over the
        first and the last ``n`` evaluations of each run ("-" where no seed has its floor, or no evaluation yet)
    """
    over = [
        np.subtract(s["curve_success_any"], floors[s["seed"]][: len(s["curve_success_any"])])
        for s in summaries
        if s["curve_success_any"] and len(floors.get(s["seed"], [])) >= len(s["curve_success_any"])
    ]
    if not over:
        return "-"
    first, last = np.mean([o[:n].mean() for o in over]), np.mean([o[-n:].mean() for o in over])
    seeds = "" if len(over) == len(summaries) else f" ({len(over)} of {len(summaries)} seeds)"
    return f"{first:+.2f} / {last:+.2f}{seeds}"


def _over_floor_by_minutes(summaries: list[dict[str, Any]], floors: dict[int, list[float]], max_minutes: float) -> list[str]:
    """
    :return: For each third of the wall-clock budget, in training minutes, the mean over seeds of each seed's mean
        any-step success minus the zero-action floor at the evaluations in that third (the last also holds the
        evaluation made as the budget ran out); "-" where a seed has no floor or no evaluation there
    """
    edges = np.linspace(0.0, max_minutes, 4)
    edges[-1] = np.inf
    cells = []
    for lo, hi in itertools.pairwise(edges):
        means = []
        for s in summaries:
            minutes, success = np.asarray(s.get("curve_train_seconds", [])) / 60, np.asarray(s["curve_success_any"])
            floor = floors.get(s["seed"], [])
            inside = np.flatnonzero((minutes >= lo) & (minutes < hi))
            if len(minutes) != len(success) or not len(inside) or len(floor) <= inside[-1]:
                break
            means.append(np.mean(success[inside] - np.asarray(floor)[inside]))
        cells.append(f"{np.mean(means):+.2f}" if len(means) == len(summaries) else "-")
    return cells


def _at_milestones(summaries: list[dict[str, Any]], milestones: Iterable[int]) -> list[str]:
    """
    :return: For each milestone, the mean over seeds of the evaluation at that env step: any-step / final-step
        success, time at goal and final distance to the goal ("-" where a seed has not evaluated there yet)
    """
    cells = []
    for step in milestones:
        rows = []
        for s in summaries:
            if step not in s["curve_timesteps"]:
                break
            i = s["curve_timesteps"].index(step)
            rows.append([s[key][i] if len(s.get(key, [])) > i else np.nan for key in MILESTONE_CURVES])
        cells.append("-" if len(rows) < len(summaries) else " / ".join(f"{v:.2f}" for v in np.mean(rows, axis=0)))
    return cells


MILESTONE_CURVES = ("curve_success_any", "curve_success_final", "curve_time_at_goal", "curve_final_distance")
# The curves that the report plots, one row of panels each, and their axis labels.
CURVE_METRICS = {"curve_success_any": "success rate (any step)", "curve_success_final": "success rate (final step)"}


def floor_curve(
    floors: dict[int, list[float]], runs: dict[str, list[dict[str, Any]]], eval_freq: int
) -> tuple[np.ndarray, np.ndarray]:
    """
    The zero-action floor to draw beside a task's curves: its mean over the seeds' floors, at the evaluations that
    the task's longest run reached (a floor file may hold more, written for another suite's runs on the same
    episodes, and a wall-clock budget ends runs before their ``steps``).

    :param floors: Seed -> the floor's any-step success at each evaluation
    :param runs: Agent -> the summaries of its runs on the task
    :param eval_freq: Env steps between two evaluations
    :return: The env steps of the evaluations and the floor there
    """
    n_evaluations = max(len(summary["curve_timesteps"]) for summaries in runs.values() for summary in summaries)
    n_points = min(n_evaluations, *(len(floor) for floor in floors.values()))
    return np.arange(1, n_points + 1) * eval_freq, np.mean([floor[:n_points] for floor in floors.values()], axis=0)


def plot_seeds(ax: plt.Axes, summaries: list[dict[str, Any]], key: str, x_key: str, scale: float, label: str) -> None:
    """
    Draw one agent's seeds: their mean and std where every seed has evaluated, and each longer run's remainder on
    its own (thin, in the mean's colour). Runs stopped by a wall-clock budget evaluate different numbers of times.

    :param ax: The axes
    :param summaries: The seeds' ``summary.json`` contents
    :param key: The curve to draw (``curve_success_any``, ...)
    :param x_key: The curve of its x values (``curve_timesteps`` or ``curve_train_seconds``)
    :param scale: Factor of the x values (1/60: seconds to minutes)
    :param label: The mean's legend label
    """
    n_points = min(len(s[key]) for s in summaries)
    curves = np.array([s[key][:n_points] for s in summaries])
    mean, std = curves.mean(0), curves.std(0)
    x = np.mean([s[x_key][:n_points] for s in summaries], axis=0) * scale
    (line,) = ax.plot(x, mean, label=label)
    ax.fill_between(x, np.clip(mean - std, 0, 1), np.clip(mean + std, 0, 1), alpha=0.15)
    for s in summaries:
        if len(s[key]) > n_points:
            rest = slice(n_points - 1, None)
            ax.plot(np.array(s[x_key][rest]) * scale, s[key][rest], color=line.get_color(), linewidth=0.8, alpha=0.6)


def write_report(suite: Suite, results: Path) -> str:
    """
    Aggregate the summaries of a suite into ``table.md`` and one ``curves_<env>.png`` per task.

    :param suite: The suite
    :param results: Its results folder
    :return: The markdown table
    """
    columns = ["task", "agent", "seeds", "steps", "success (final step)", "success (any step)", "time at goal",
               "wall time (s)", "env steps to 0.9 (any step)",
               "any step over the zero-action floor, first / last 5 evaluations"]  # fmt: skip
    lines = ["| " + " | ".join(columns) + " |", "|" + " --- |" * len(columns)]
    milestone_lines: list[str] = []
    # Tasks on a wall-clock budget are also read by training minutes: their runs end at different env steps.
    minutes_lines: list[str] = []
    milestones = sorted({step for task in suite.tasks.values() for step in task.milestones})
    commands, machines = [], set()
    for env_id, task in suite.tasks.items():
        runs = {
            agent: [
                json.loads(p.read_text())
                for p in sorted((results / env_id.replace("/", "_") / agent).glob("seed_*/summary.json"))
            ]
            for agent in task.agents or suite.agents
        }
        runs = {agent: summaries for agent, summaries in runs.items() if summaries}
        if not runs:  # no figure of empty axes for a task none of whose jobs has run here
            continue
        # Any-step (top) and final-step (bottom) success against env steps and, where the runs recorded it, against
        # training wall-clock seconds.
        fig, axes = plt.subplots(len(CURVE_METRICS), 2, figsize=(11, 3.4 * len(CURVE_METRICS)), squeeze=False)
        # The never-moving policy on each seed's evaluation episodes, where benchmarks.zero_action has written it.
        floors = {
            int(path.stem.rsplit("_", 1)[1]): json.loads(path.read_text())
            for path in results.glob(floor_file(results, env_id, "*").name)
        }
        for agent, summaries in runs.items():
            final, any_step = [s["success_final"] for s in summaries], [s["success_any"] for s in summaries]
            # Runs made before time at goal was measured lack it.
            at_goal = [s["time_at_goal"] for s in summaries if "time_at_goal" in s]
            # Runs that a working period stopped (--session-minutes) count, marked: their next launch goes on.
            in_progress = sum(not s.get("complete", True) for s in summaries)
            seeds = f"{len(summaries)}" + (f" ({in_progress} in progress)" if in_progress else "")
            lines.append(
                f"| {env_id} | {agent} | {seeds} | {_steps_range(summaries)} "
                f"| {_mean_std(final)} | {_mean_std(any_step)} | {_mean_std(at_goal) if at_goal else '-'} "
                f"| {np.mean([s['train_seconds'] for s in summaries]):.0f} "
                f"| {_steps_to(summaries, 0.9)} | {_over_floor(summaries, floors)} |"
            )
            if task.milestones:
                milestone_lines.append(f"| {env_id} | {agent} | " + " | ".join(_at_milestones(summaries, milestones)) + " |")
            if task.max_minutes:
                cells = [f"{task.max_minutes:g}", *_over_floor_by_minutes(summaries, floors, task.max_minutes)]
                minutes_lines.append(f"| {env_id} | {agent} | " + " | ".join(cells) + " |")
            commands.append(summaries[0].get("command", "").replace(f"{ROOT}/", ""))
            machines.update(s["machine"] for s in summaries if "machine" in s)
            x_keys = {"curve_timesteps": 1.0}
            if all("curve_train_seconds" in s for s in summaries):
                x_keys["curve_train_seconds"] = 1 / 60
            for row, key in zip(axes, CURVE_METRICS, strict=True):
                for ax, (x_key, scale) in zip(row, x_keys.items(), strict=False):
                    plot_seeds(ax, summaries, key, x_key, scale, label=f"{agent} ({len(summaries)} seeds)")
        if floors:
            label = f"zero action (same episodes, {len(floors)} seeds)"
            axes[0, 0].plot(*floor_curve(floors, runs, task.eval_freq), color="grey", linestyle="--", label=label)
        for row, ylabel in zip(axes, CURVE_METRICS.values(), strict=True):
            for ax, xlabel in zip(row, ["env steps", "training wall-clock (minutes, mean over seeds)"], strict=True):
                ax.set(xlabel=xlabel, ylabel=ylabel, ylim=(-0.02, 1.02), title=env_id)
                ax.grid(alpha=0.3)
                if ax.get_legend_handles_labels()[0]:  # the wall-clock axes are empty where runs did not record it
                    ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(results / f"curves_{env_id.replace('/', '_')}.png", dpi=120)
        plt.close(fig)
    if milestone_lines:
        header = ["task", "agent", *(f"{step:,} steps" for step in milestones)]
        lines += ["", "Any-step / final-step success / time at goal / final distance to the goal, at each milestone:", ""]
        lines += ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header), *milestone_lines]
    if minutes_lines:
        header = ["task", "agent", "budget (minutes)", "first third", "second third", "last third"]
        lines += ["", "Any-step success over the zero-action floor by thirds of the training minutes (mean over seeds):", ""]
        lines += ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header), *minutes_lines]
    if machines:
        lines += ["", "Machines: " + "; ".join(sorted(machines))]
    if any(commands):
        lines += ["", "One job's command per (task, agent), seed aside:", "", *(f"    {c}" for c in commands if c)]
    table = "\n".join(lines) + "\n"
    (results / "table.md").write_text(table)
    if suite.distance_figure:
        _draw_final_distances(suite, results)
    return table


def final_distances(suite: Suite, results: Path) -> dict[str, list[tuple[int, float, float, int]]]:
    """
    :return: Per agent, for each task (its index in ``suite.tasks``) with runs: the mean and std over seeds of the final
        model's distance to the goal, and the number of seeds
    """
    points: dict[str, list[tuple[int, float, float, int]]] = {}
    for agent in suite.agents:
        for index, env_id in enumerate(suite.tasks):
            paths = sorted((results / env_id.replace("/", "_") / agent).glob("seed_*/summary.json"))
            distances = [json.loads(path.read_text())["final_distance"] for path in paths]
            if distances:
                points.setdefault(agent, []).append(
                    (index, float(np.mean(distances)), float(np.std(distances)), len(distances))
                )
    return points


def _draw_final_distances(suite: Suite, results: Path) -> None:
    """``final_distance.png``: each agent's final distance to the goal (mean and std over seeds) across the tasks."""
    fig, ax = plt.subplots(figsize=(6, 3.6))
    names = [env_id.split("/")[-1] for env_id in suite.tasks]
    for agent, points in final_distances(suite, results).items():
        x, mean, std, n = (np.array(column) for column in zip(*points, strict=True))
        seeds = f"{n.min()}" if n.min() == n.max() else f"{n.min()}-{n.max()}"
        ax.errorbar(x, mean, yerr=std, marker="o", capsize=3, label=f"{agent} ({seeds} seeds)")
    ax.set_xticks(range(len(names)), names, rotation=15, fontsize=7)
    ax.set(ylabel="final distance to the goal (lower is better)", title="final model, deterministic episodes")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(results / "final_distance.png", dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("suite", choices=list(SUITES))
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="default: the suite's seeds")
    parser.add_argument("--tasks", nargs="+", default=None, help="run these of the suite's env ids only (default: all)")
    parser.add_argument("--agents", nargs="+", default=None, help="run these of the suite's agents only (default: all)")
    parser.add_argument("--launcher", default="local", choices=["local", "ray", "submitit"])
    parser.add_argument("--workers", type=int, default=2, help="jobs run at once by the local launcher (one core each)")
    parser.add_argument("--ray-address", default=None, help="a running Ray cluster (default: start a local one)")
    parser.add_argument("--slurm-partition", default=None, help="Slurm partition of the submitit launcher")
    parser.add_argument("--report", action="store_true", help="only aggregate the runs that exist")
    parser.add_argument("--results", type=Path, default=None, help="default: benchmarks/results/<suite>")
    parser.add_argument(
        "--session-minutes",
        type=float,
        default=None,
        help="training minutes of each job in this launch; a job stopped there goes on at the next launch",
    )
    args = parser.parse_args()
    suite, results = SUITES[args.suite], args.results or RESULTS / args.suite
    if not args.report:
        slurm = {"slurm_partition": args.slurm_partition} if args.slurm_partition else {}
        jobs = suite_jobs(suite, results, args.seeds, args.session_minutes)
        for name, chosen, known in (("task", args.tasks, suite.tasks), ("agent", args.agents, {j.agent for j in jobs})):
            if chosen and not set(chosen) <= set(known):
                parser.error(f"{args.suite} has no {name} {sorted(set(chosen) - set(known))}: choose among {sorted(known)}.")
        jobs = [j for j in jobs if (not args.tasks or j.env_id in args.tasks) and (not args.agents or j.agent in args.agents)]
        launch(jobs, args.launcher, args.workers, args.ray_address, slurm, results / "submitit")
    print(write_report(suite, results))


if __name__ == "__main__":
    main()
