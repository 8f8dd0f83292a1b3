"""The benchmark suites by name: which agents run on which tasks, with which budgets and seeds."""

from dataclasses import dataclass, field
from typing import Any

from benchmarks.agents import (
    ABLATION_AGENTS,
    ACTOR_GOALS,
    DATA_AXIS,
    OTHER_CONTRASTIVE_LOSSES,
    REACH_AND_STAY_ABLATIONS,
    REACH_AND_STAY_CHANGES,
    REACH_AND_STAY_RECIPES,
    REACH_AND_STAY_SHORT_HORIZON,
    WEIGHT_DECAYS,
)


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
    # Every critic objective, same budget (benchmarks/experiments/objectives.md).
    "objectives": Suite(
        tasks={
            "FetchReach-v4": Task(20_000, 2_500),
            "FetchPush-v4": Task(20_000, 2_500),
            "sb3_contrastive/PointSpiral11x11-v0": Task(30_000, 2_500, seeds=(0, 1)),
        },
        agents=["contrastive_rl", *(f"contrastive_rl_{loss}" for loss in OTHER_CONTRASTIVE_LOSSES)],
        seeds=[0],
    ),
    # The paper code's details, one at a time and together, on the fast rungs (benchmarks/experiments/ablations.md).
    "ablations": Suite(
        tasks={
            "sb3_contrastive/PointReach-v0": Task(10_000, 1_000, eval_episodes=30),
            "FetchReach-v4": Task(
                8_000, 1_000, eval_episodes=30, agents=(*ABLATION_AGENTS, "contrastive_rl", "sac_her", "td3_her")
            ),
            # The mazes: the defaults without the code's details against the shipped ones (the baselines' maze runs
            # are the quick suite's).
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
    # details (benchmarks/experiments/fetch_push_goals.md), and the baselines, each with its yaml entry.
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
    # with its yaml entry (benchmarks/experiments/hard_tasks.md).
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
        # With the paper's other two agents (the model-based baseline and online GCBC), at the same budget.
        agents=["contrastive_rl", "sac_her", "td3_her", "model_based", "gcbc"],
        seeds=[0, 1],
    ),
    # FetchPush at 60 minutes a run (two side by side): ContrastiveRL's shipped entry against SAC + HER and
    # TD3 + HER at their better update-to-data ratio, and the paper's other two agents (the model-based baseline and
    # online GCBC) (benchmarks/experiments/fetch_push_60.md).
    "fetch_push_60": Suite(
        tasks={"FetchPush-v4": Task(4_000_000, 10_000, max_minutes=60)},
        agents=["contrastive_rl", "sac_her_utd_1_8", "sac_her_zoo_push_utd_1_8", "td3_her_utd_1_8", "model_based", "gcbc"],
        seeds=[0, 1, 2],
    ),
    # The paper's image maze against its state twin (benchmarks/experiments/image_maze.md): ContrastiveRL's image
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
    # goes on with `train_eval --resume`; benchmarks/experiments/fetch_push_1m.md).
    "fetch_push_1m": Suite(
        tasks={"FetchPush-v4": PAPER_BUDGET},
        agents=["contrastive_rl", "sac_her_8envs_utd_1_8"],
        seeds=[0],
    ),
    # Push, and hold it there: the FetchPush entry and one change at a time, at 250k env steps on two
    # seeds; time at goal and final-step success first, any-step and the block's final distance beside them. The
    # last two agents are the entry on the overlapped loops (envs stepping while the learner trains), whose curves
    # must match the entry's.
    "push_hold": Suite(
        tasks={
            "FetchPush-v4": Task(250_000, 25_000, checkpoint_freq=25_000, milestones=(100_000, 150_000, 250_000)),
        },
        agents=[
            "contrastive_rl",
            "contrastive_rl_block_goal",
            "contrastive_rl_gripper_free_goal",
            "contrastive_rl_gripper_behind_goal",
            "contrastive_rl_hold_goal",
            "contrastive_rl_paper_goal",
            "contrastive_rl_hold_goal_layer_norm",
            "contrastive_rl_16_per_episode",
            "contrastive_rl_gamma_0_9",
            "contrastive_rl_layer_norm",
            "contrastive_rl_residual_5x256",
            "contrastive_rl_step_envs_while_training",
            "contrastive_rl_overlapped_loop",
        ],
        seeds=[0, 1],
    ),
    # SB3's HER agents as SB3's maintainers configure them (observations normalised, rewards not) beside the
    # entry, at the paper's budget on two seeds: SAC at its strongest CPU setting and rl-zoo's TQC scaled for a CPU
    # (benchmarks/experiments/her_baselines.md).
    "her_baselines": Suite(
        tasks={"FetchPush-v4": PAPER_BUDGET},
        # contrastive_rl: the entry as it ships, whose runs are push_hold's hold + layer norm rung (a link to them);
        # contrastive_rl_paper_goal: the entry before hold and layer norm, as it ran here.
        agents=[
            "contrastive_rl",
            "contrastive_rl_paper_goal",
            "sac_her_batch_1024_utd_1_8",
            "tqc_her_cpu",
            "tqc_her_cpu_utd_1_2",
        ],
        seeds=[0, 1],
    ),
    # fetch_push_1m's protocol on sawyer push with the paper code's 7-d goal, through its yaml entry
    # (benchmarks/experiments/sawyer_push_1m.md), beside SAC + HER and TQC + HER scaled to this CPU (its sawyer entry),
    # and SAC + HER with batch 1024, the one HER baseline that learned FetchPush on this CPU (her_baselines.md).
    "sawyer_push_1m": Suite(
        tasks={"sb3_contrastive/SawyerPushStateGoal-v0": PAPER_BUDGET},
        agents=[
            "contrastive_rl",
            "sac_her_8envs_utd_1_8_sawyer",
            "tqc_her_cpu",
            "sac_her_batch_1024_utd_1_8",
            "contrastive_rl_sawyer_hold_goal_layer_norm",
        ],
        seeds=[0],
    ),
    # F.2 (Fig. 9): contrastive RL against the model-based baseline on sawyer push, the 7-d goal's first 1, 3, 5 and 7
    # entries, by the final distance to the whole goal. The paper does not give F.2's budget (its runs are 1M env steps);
    # 20k steps with 1,000 random ones fit a working period (benchmarks/experiments/goal_dimension.md).
    "goal_dimension": Suite(
        tasks={
            f"sb3_contrastive/SawyerPush{ids}-v0": Task(20_000, 5_000, eval_episodes=20, overrides=QUICK_WARMUP)
            for ids in ("GoalDims1", "GoalDims3", "GoalDims5", "GoalDims7")
        },
        agents=["contrastive_rl", "model_based"],
        seeds=[0, 1],
        distance_figure=True,
    ),
    # F.3 (Fig. 10): goals for the actor loss from future states, random states, or both, on the paper's NCE
    # (benchmarks/experiments/actor_goals.md).
    "actor_goals": Suite(
        tasks={
            "sb3_contrastive/PointReach-v0": Task(10_000, 1_000, eval_episodes=30),
            "FetchReach-v4": Task(8_000, 1_000, eval_episodes=30),
        },
        agents=[f"contrastive_rl_actor_goals_{name}" for name in ACTOR_GOALS],
        seeds=[0, 1],
    ),
    # Learning per env step (benchmarks/experiments/ladder_reach.md, ladder_fetch_push.md, ladder_sawyer_push.md): the
    # yaml entries, TD InfoNCE and the recipes that followed the paper, with SAC + HER (rl-zoo's reach entry) as the
    # reference on every rung. The committed contrastive_rl rows of the reach rungs ran the paper's binary NCE at
    # gamma 0.99 (the entries of `git show 42a547f~1:zoo_hyperparams/contrastive_rl.yml`); the reach entries hold
    # JAXGCRL at gamma 0.9 (benchmarks/experiments/reach_and_stay.md).
    "ladder": Suite(
        tasks={
            "sb3_contrastive/PointReach-v0": Task(10_000, 1_000, eval_episodes=30),
            "FetchReach-v4": Task(8_000, 1_000, eval_episodes=30),
            # The push rung: the best two of the reach rungs and the -L2 energy that keeps PointReach at the goal, on
            # the shipped entry's envs, goal and UTD, and the shipped entry at the paper code's one update per env step
            # (learning per env step is this rung's axis). The shipped entry's own runs at this protocol are
            # fetch_push_60's (evaluated every 10k). TD InfoNCE's recipe, level with STABLE_CRL over the reach rungs:
            # its paper reports online gains on Fetch push among others. Then both with the entry's actor goals, and the
            # entry with weight decay, with batches that hold 16 transitions per episode, and with layer norm.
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
            # rungs' (JAXGCRL) and SAC + HER's sawyer setting (the shipped entry's 1M run: sawyer_push_1m).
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
    # The ladder's data axis (benchmarks/experiments/data_axis.md): the FetchPush entry at other numbers of
    # envs and updates per env step, at fetch_push_60's protocol (60 minutes a run, two side by side), whose
    # contrastive_rl runs are its (4 envs, 1/2) point on another machine.
    "data_axis": Suite(
        tasks={"FetchPush-v4": Task(4_000_000, 10_000, max_minutes=60)},
        agents=[f"contrastive_rl_{n_envs}envs_utd_1_{k}" for n_envs, k in DATA_AXIS],
        seeds=[0, 1],
    ),
    # JAXGCRL stays at the goal on PointReach where the defaults drift off it: its choices undone one at a time
    # (the full recipe's runs are the ladder's; benchmarks/experiments/reach_and_stay.md). The committed PointReach and
    # FetchReach rows ran at gamma 0.99; the two yaml entries hold gamma 0.9 (so there the *_gamma_0_9 agents are the
    # entries' gamma). On ArmReach, a reaching task of our own (torque control: staying takes braking), the -L2 energy
    # that keeps PointReach at the goal against the paper's NCE, the full JAXGCRL recipe and SAC + HER, at 15k env steps.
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
