"""Contrastive RL (Eysenbach, Zhang, Salakhutdinov and Levine, NeurIPS 2022)."""

import io
import pathlib
import re
import time
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.base_class import maybe_make_env
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import is_image_space, preprocess_obs
from stable_baselines3.common.save_util import load_from_pkl
from stable_baselines3.common.torch_layers import CombinedExtractor
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import (
    FloatSchedule,
    configure_logger,
    get_parameters_by_name,
    polyak_update,
    update_learning_rate,
)
from torch import nn

from sb3_contrastive.common.augmentations import random_shift
from sb3_contrastive.common.buffers import EpisodicGoalBuffer, GoalReplayBufferSamples
from sb3_contrastive.common.callbacks import GradientStepProgressBar
from sb3_contrastive.common.datasets import DatasetSource, check_episode, load_episodes
from sb3_contrastive.common.losses import (
    INFONCE_DIRECTIONS,
    c_learning_loss,
    c_learning_weights,
    infonce_loss,
    logit_separation,
    nce_loss,
    td_infonce_loss,
)
from sb3_contrastive.common.precision import PRECISIONS, autocast
from sb3_contrastive.common.random_state import get_random_state, set_random_state
from sb3_contrastive.common.spaces import check_goal_env_spaces
from sb3_contrastive.crl.policies import DENSITY_COMPONENTS, ContrastivePolicy, MultiInputPolicy

SelfContrastiveRL = TypeVar("SelfContrastiveRL", bound="ContrastiveRL")

# The TD objectives: C-learning's (appendix D) and TD InfoNCE (Zheng et al., ICLR 2024). They read the next
# state and bootstrap from a target critic.
C_LEARNING_LOSSES = ("nce+c_learning", "c_learning")
TD_LOSSES = (*C_LEARNING_LOSSES, "td_infonce")
CRITIC_LOSSES = ("nce", *INFONCE_DIRECTIONS, *TD_LOSSES, "model_based")
# Policy options that ContrastiveRL sets unless policy_kwargs does (benchmarks/RESULTS.md, "ablations"): the
# paper code's softplus std (as good as the clamp on the fast tasks, and its gradient never dies). Passed here,
# not as the policy's default, so that zips saved before the option existed (whose policy_kwargs lack it)
# load with the clamped std they were trained with. The paper code's initialisation (weight_init="reference")
# measured worse than PyTorch's on PointReach and FetchReach and stays an option.
POLICY_DEFAULTS: dict[str, Any] = {"actor_std": "softplus"}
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


class ContrastiveRL(OffPolicyAlgorithm):
    """
    Contrastive RL: goal-conditioned RL whose critic ``f(s, a, g) = phi(s, a) . psi(g)`` is trained by
    contrastive learning to classify future goals of a transition against goals of other transitions.
    No reward and no TD backup are used: at the NCE optimum ``exp f`` is (up to a constant) the
    discounted occupancy ``p(s_t+ = g | s, a) / p(g)``, i.e. the Q-function of the goal-reaching reward
    (Proposition 1). The actor maximises ``f(s, pi(s, g), g)``.

    Paper: https://arxiv.org/abs/2206.07568. Defaults follow its Table 2 (state-based, online).

    :param policy: The policy model to use (``"MultiInputPolicy"`` or a ``ContrastivePolicy`` subclass)
    :param env: The goal-conditioned environment (Dict observations) to learn from
        (if registered in Gymnasium, can be str; can be None for loading trained models)
    :param learning_rate: Adam learning rate of the actor, the critic and the entropy coefficient
        (can be a function of the remaining progress)
    :param actor_learning_rate: The actor's own learning rate, or schedule (TD InfoNCE's code: 5e-5 against its
        critic's 3e-4); None: ``learning_rate``
    :param buffer_size: Size of the replay buffer, in stored states
    :param learning_starts: How many random-action steps to collect before learning starts
    :param batch_size: Minibatch size B of each gradient update (each batch gives B^2 critic pairs)
    :param transitions_per_episode: Transitions of one episode in each batch. 1 (the paper code's batches, one
        transition per episode): independent draws, so a row's negatives are other episodes' goals, which a critic
        can tell apart by what stays fixed in an episode. k > 1: B / k episodes and k transitions of each, so that
        k - 1 of each row's negatives are goals from its own episode and the critic must also rank those.
        Each row is still a uniform draw of the buffer; the critic's optimum then divides ``p(g | s, a)`` by a
        mixture of the goals' marginal and its episode's own goals, in proportion ``(k - 1) / (B - 1)``.
    :param gamma: The discount factor of the future-goal distribution
    :param train_freq: Collect this many steps per env between two training phases
        (or a tuple of frequency and unit, like ``(16, "step")``)
    :param gradient_steps: Gradient steps of each training phase (-1: as many as env steps collected)
    :param loss: Critic objective: ``"nce"`` (binary NCE, the paper's default), ``"cpc"`` (InfoNCE over
        the goals of each row, appendix C), ``"cpc_backward"`` (InfoNCE over the state-actions of each
        goal), ``"cpc_symmetric"`` (the mean of both), ``"nce+c_learning"`` (appendix D: NCE plus
        C-learning's TD term), ``"c_learning"`` (the TD term alone, next-state positives) or ``"td_infonce"``
        (TD InfoNCE, Zheng et al. ICLR 2024: forward InfoNCE whose future is bootstrapped from the next state,
        with a goal-conditioned ``phi(s, a, g)``). The TD objectives keep a Polyak target critic and default to
        twin critics (``n_critics=2``). ``"model_based"`` is the paper's model-based baseline: instead of a
        contrastive critic, a mixture density ``log p(s_t+ = g | s, a)`` fit by maximum likelihood to the future
        goals (``FutureStateModel``; ``policy_kwargs["density_components"]`` Gaussians, ``DENSITY_COMPONENTS``
        by default), which the actor maximises as its critic.
    :param logsumexp_coef: Coefficient of the ``logsumexp^2`` regulariser of the InfoNCE losses
    :param tau: Polyak coefficient of the target critic of the TD objectives (0.005 in the paper)
    :param ent_coef: Entropy coefficient alpha of the actor loss: a float (0 for state-based tasks, as in
        the paper), or ``"auto"`` (``"auto_0.1"`` to start at 0.1) to learn it towards ``target_entropy``
    :param target_entropy: Target entropy when alpha is learned: a float, ``"auto"`` (``-dim(a)``, as for image
        tasks) or ``"auto_<k>"`` (``-k dim(a)``, e.g. ``"auto_0.5"`` as JaxGCRL)
    :param random_goal_fraction: Fraction of actor-loss goals that are random goals (the goals of other
        transitions of the batch); the rest are the transitions' own future goals. 0.5 as in the paper's code
        (its Table 2 says 1.0, which measured worse on PointReach: benchmarks/RESULTS.md, "ablations"); 0.0
        offline (Table 3).
    :param double_actor_batch: If True (the paper's code), the actor loss sees every row twice, with its own
        future goal and with a random goal, the two halves weighted ``1 - random_goal_fraction`` and
        ``random_goal_fraction``; if False, each row gets one goal, random with probability ``random_goal_fraction``.
        Models saved before this option existed train on with the current default
    :param bc_coef: Weight of behaviour cloning in the actor loss, ``bc_coef * -log pi(a_data | s, g) +
        (1 - bc_coef) * actor_loss`` (0.05 for offline training in the paper's code; 0 online). At 1 the critic is
        neither used nor trained: goal-conditioned behaviour cloning (``GCBC``)
    :param relabel_epsilon: Filtered relabeling (Sec. 4.5): train only on transitions whose action is about
        as likely under the relabelled goal as under the commanded one,
        ``|log pi(a | s, g) - log pi(a | s, g_commanded)| <= relabel_epsilon``. None (the paper's default): no filter.
    :param image_shift: DrQ's augmentation (Kostrikov et al. 2021): every image of a training batch (image
        observations and image goals) is shifted by its own random offset of up to ``image_shift`` pixels, the
        border replicated. 0 (the paper's contrastive RL): off
    :param precision: Arithmetic of the gradient updates: ``"float32"`` (the paper's), or ``"bfloat16"``, mixed
        precision: the networks' matmuls and convolutions in bfloat16 (``torch.autocast``, convolution weights
        channels-last), their weights, the logits, the action distributions and the losses in float32. On CPUs with
        bfloat16 matrix units (Intel AMX) image updates run about 1.6 times as fast
        (benchmarks/RESULTS.md, "Image updates"); on other CPUs measure first (``python -m benchmarks.speed
        --costs``). Collection runs in float32 either way
    :param replay_buffer_class: Replay buffer class (an ``EpisodicGoalBuffer`` subclass)
    :param replay_buffer_kwargs: Keyword arguments of the replay buffer
    :param policy_kwargs: Keyword arguments of the policy (``net_arch``, ``repr_dim``, ``n_critics``,
        ``state_keys``, ``goal_key``, ``achieved_goal_key``, ...); ``POLICY_DEFAULTS`` fills those it does not set
    :param stats_window_size: Window size for the rollout logging, in episodes
    :param tensorboard_log: The log location for tensorboard (if None, no logging)
    :param verbose: Verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run ("auto": cuda when available)
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    # Image keys get the Nature CNN through CombinedExtractor, so one policy serves state and image tasks.
    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MultiInputPolicy": MultiInputPolicy,
        "CnnPolicy": MultiInputPolicy,
    }
    policy: ContrastivePolicy
    replay_buffer: EpisodicGoalBuffer | None  # type: ignore[assignment]

    def __init__(
        self,
        policy: str | type[ContrastivePolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 3e-4,
        actor_learning_rate: float | Schedule | None = None,
        buffer_size: int = 1_000_000,
        learning_starts: int = 10_000,
        batch_size: int = 256,
        transitions_per_episode: int = 1,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 16,
        gradient_steps: int = 16,
        loss: str = "nce",
        logsumexp_coef: float = 1e-2,
        tau: float = 0.005,
        ent_coef: str | float = 0.0,
        target_entropy: str | float = "auto",
        random_goal_fraction: float = 0.5,
        double_actor_batch: bool = True,
        bc_coef: float = 0.0,
        relabel_epsilon: float | None = None,
        image_shift: int = 0,
        precision: str = "float32",
        replay_buffer_class: type[EpisodicGoalBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        policy_kwargs = {**POLICY_DEFAULTS, **(policy_kwargs or {})}
        if env is not None:
            env = maybe_make_env(env, verbose)
            # Before SB3's own checks, so that a wrong env gets the goal-specific message.
            key_kwargs = ("state_keys", "goal_key", "achieved_goal_key")
            check_goal_env_spaces(
                env.observation_space, env.action_space, **{k: v for k, v in policy_kwargs.items() if k in key_kwargs}
            )
        super().__init__(
            policy,
            env,  # type: ignore[arg-type]
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            replay_buffer_class=replay_buffer_class,  # type: ignore[arg-type]
            replay_buffer_kwargs=replay_buffer_kwargs,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.Box,),
            support_multi_env=True,
        )
        self.actor_learning_rate = actor_learning_rate
        self.transitions_per_episode = transitions_per_episode
        self.loss = loss
        self.logsumexp_coef = logsumexp_coef
        self.tau = tau
        self.ent_coef = ent_coef
        self.target_entropy = target_entropy
        self.random_goal_fraction = random_goal_fraction
        self.double_actor_batch = double_actor_batch
        self.bc_coef = bc_coef
        self.relabel_epsilon = relabel_epsilon
        self.image_shift = image_shift
        self.precision = precision
        self.log_ent_coef: th.Tensor | None = None
        self.ent_coef_optimizer: th.optim.Adam | None = None
        # The random generators' states when the model was saved; loading restores them, so that training
        # goes on as if it had not stopped.
        self.random_state: dict[str, Any] | None = None
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if not (isinstance(self.policy_class, type) and issubclass(self.policy_class, ContrastivePolicy)):
            raise TypeError(
                f"The policy {self.policy_class} is not a ContrastivePolicy: a zip saved by another algorithm "
                "must be loaded with that algorithm's class (e.g. SAC.load), not ContrastiveRL.load."
            )
        if self.loss not in CRITIC_LOSSES:
            raise ValueError(f"Unknown critic loss {self.loss!r}: choose one of {CRITIC_LOSSES}.")
        for name in ("random_goal_fraction", "bc_coef", "tau"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {getattr(self, name)}.")
        if not (isinstance(self.transitions_per_episode, int) and 1 <= self.transitions_per_episode <= self.batch_size):
            raise ValueError(
                f"transitions_per_episode must be an int from 1 (independent transitions) to batch_size "
                f"({self.batch_size}), got {self.transitions_per_episode!r}."
            )
        if not (isinstance(self.image_shift, int) and self.image_shift >= 0):
            raise ValueError(f"image_shift is a number of pixels: an int >= 0 (0: no augmentation), got {self.image_shift!r}.")
        if self.precision not in PRECISIONS:
            raise ValueError(f"Unknown precision {self.precision!r}: choose one of {PRECISIONS}.")
        if self.relabel_epsilon is not None and self.relabel_epsilon < 0:
            raise ValueError(f"relabel_epsilon must be None (no filter) or >= 0, got {self.relabel_epsilon}.")
        if self.loss in TD_LOSSES:
            # Saved in the model's policy_kwargs, so that loading rebuilds the same networks. TD InfoNCE's critic
            # reads the goal in phi too, as its code's does (phi(s, a, g) . psi(s_future)) unless policy_kwargs say not.
            goal_conditioned = {"goal_conditioned_critic": True} if self.loss == "td_infonce" else {}
            self.policy_kwargs = {"n_critics": 2, **goal_conditioned, **self.policy_kwargs, "target_critic": True}
        elif self.loss == "model_based":
            self.policy_kwargs = {"density_components": DENSITY_COMPONENTS, **self.policy_kwargs}
            if self.policy_kwargs["density_components"] < 1:
                raise ValueError("loss='model_based' fits a mixture density: density_components must be >= 1.")
        if self.loss != "model_based" and self.policy_kwargs.get("density_components"):
            raise ValueError(
                "density_components builds the model-based baseline's critic: use loss='model_based' with it, "
                f"not {self.loss!r}."
            )
        if self.loss not in TD_LOSSES and self.policy_kwargs.get("goal_conditioned_critic"):
            raise ValueError(
                "goal_conditioned_critic is TD InfoNCE's critic, whose phi reads each row's random goal: use "
                f"loss='td_infonce' with it, not {self.loss!r}."
            )
        if self.bc_coef == 1.0 and self.policy_kwargs.get("actor_encoder") == "critic":
            raise ValueError(
                "bc_coef=1 clones behaviour without training the critic, so the actor cannot read the critic's "
                "encoder: use actor_encoder='own' (the default) with it."
            )
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space, self.action_space, self.lr_schedule, **self.policy_kwargs
        )
        self.policy = self.policy.to(self.device)
        if self.precision == "bfloat16":  # oneDNN's and cuDNN's fast bfloat16 convolutions are channels-last
            self.policy = self.policy.to(memory_format=th.channels_last)  # type: ignore[call-overload]
        self.actor = self.policy.actor
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target
        if self.critic_target is not None:
            self._critic_running_stats = get_parameters_by_name(self.critic, ["running_"])
            self._critic_target_running_stats = get_parameters_by_name(self.critic_target, ["running_"])
        self._convert_train_freq()
        # Without an env (e.g. `load` for evaluation) no buffer is allocated; `_setup_learn` builds it when needed.
        if self.env is not None:
            self._setup_replay_buffer()

        if isinstance(self.target_entropy, str):
            if not re.fullmatch(r"auto(_[0-9.]+)?", self.target_entropy):
                raise ValueError(
                    f"target_entropy must be a float, 'auto' or 'auto_<k>' (-k dim(a)), got {self.target_entropy!r}."
                )
            per_dim = float(self.target_entropy.split("_")[1]) if "_" in self.target_entropy else 1.0
            self.target_entropy = -per_dim * float(np.prod(self.action_space.shape))  # type: ignore[arg-type]
        self.target_entropy = float(self.target_entropy)
        if isinstance(self.ent_coef, str) and self.ent_coef.startswith("auto"):
            init_value = float(self.ent_coef.split("_")[1]) if "_" in self.ent_coef else 1.0
            if init_value <= 0:
                raise ValueError(f"The initial value of ent_coef must be positive, got {self.ent_coef!r}.")
            self.log_ent_coef = th.log(th.full((1,), init_value, device=self.device)).requires_grad_(True)
            self.ent_coef_optimizer = th.optim.Adam([self.log_ent_coef], lr=self.lr_schedule(1))
        else:
            self.ent_coef_tensor = th.tensor(float(self.ent_coef), device=self.device)
        if self.random_state is not None:  # a loaded model: its generators go on from where they were saved
            set_random_state(self.random_state, self.action_space)

    def _setup_lr_schedule(self) -> None:
        super()._setup_lr_schedule()
        lr = self.actor_learning_rate
        self.actor_lr_schedule = self.lr_schedule if lr is None else FloatSchedule(lr)

    def _update_learning_rate(self, optimizers: list[th.optim.Optimizer] | th.optim.Optimizer) -> None:
        optimizers = optimizers if isinstance(optimizers, list) else [optimizers]
        super()._update_learning_rate([optimizer for optimizer in optimizers if optimizer is not self.actor.optimizer])
        if self.actor.optimizer in optimizers:
            actor_lr = self.actor_lr_schedule(self._current_progress_remaining)
            update_learning_rate(self.actor.optimizer, actor_lr)
            if self.actor_learning_rate is not None:
                self.logger.record("train/actor_learning_rate", actor_lr)

    def _setup_replay_buffer(self) -> None:
        if self.replay_buffer is not None:
            return
        buffer_class = self.replay_buffer_class or EpisodicGoalBuffer
        if not issubclass(buffer_class, EpisodicGoalBuffer):
            raise TypeError(
                "ContrastiveRL samples whole episodes: replay_buffer_class must subclass EpisodicGoalBuffer, "
                f"got {buffer_class}."
            )
        buffer_kwargs = {
            "gamma": self.gamma,
            "achieved_goal_key": self.policy.achieved_goal_key,
            "desired_goal_key": self.policy.goal_key,
            # The commanded goal too, which filtered relabeling compares against.
            "observation_keys": list(dict.fromkeys([*self.policy.state_keys, self.policy.goal_key])),
            **self.replay_buffer_kwargs,
        }
        self.replay_buffer = buffer_class(
            self.buffer_size,
            self.observation_space,  # type: ignore[arg-type]
            self.action_space,
            device=self.device,
            n_envs=self.n_envs,
            **buffer_kwargs,
        )

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        if self.replay_buffer is None:
            self._setup_replay_buffer()
        elif reset_num_timesteps or self._last_obs is None:
            # The env is about to be reset: the episodes it was in the middle of end here.
            self.replay_buffer.truncate_last_trajectory()
        assert self.env is not None and self.replay_buffer is not None
        if self.replay_buffer.n_envs != self.env.num_envs:
            raise ValueError(
                f"The replay buffer holds episodes of {self.replay_buffer.n_envs} envs but the env has "
                f"{self.env.num_envs}: train with the same number of envs, or start a new buffer (model.replay_buffer = None)."
            )
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        assert self.replay_buffer is not None
        if self.replay_buffer.n_transitions == 0:
            return  # Goals are future states: learning waits for the first finished episode.
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers.append(self.ent_coef_optimizer)
        self._update_learning_rate(optimizers)
        if self.bc_coef == 1.0:
            self._train_behaviour_cloning(gradient_steps, batch_size)
            return
        actor_params = list(self.actor.parameters())
        next_state_fraction = {"c_learning": 1.0, "nce+c_learning": (1 - self.gamma) / (2 - self.gamma)}.get(self.loss, 0.0)
        critic_losses, actor_losses, log_probs, ent_coefs, kept, td_weights = [], [], [], [], [], []

        for _ in range(gradient_steps):
            data = self.replay_buffer.sample(
                batch_size,
                env=self._vec_normalize_env,
                next_state_fraction=next_state_fraction,
                next_observations=self.loss in TD_LOSSES,
                transitions_per_episode=self.transitions_per_episode,
            )
            if self.relabel_epsilon is not None:
                data = self._filter_relabelled(data)
                kept.append(len(data.actions) / batch_size)
                if len(data.actions) < 2:
                    continue  # Nothing to contrast.
            data = self._augment(data)
            with autocast(self.device, self.precision):  # the forward passes; the backward ones run outside
                states = self.policy.state(data.observations)
                # Random goals: row i takes the goal of row i - 1. A goal-conditioned phi (TD InfoNCE) reads them.
                random_goals = data.goals.roll(1, dims=0)

                # Critic: B x B logits, positives on the diagonal, the other rows' goals as negatives.
                state_features = self.critic.state_features(self.policy.critic_input(states, random_goals))
                phi = self.critic.phi_from_features(state_features, data.actions)
                goal_features = self.critic.goal_features({self.policy.goal_key: data.goals})
                psi = self.critic.psi_from_features(goal_features)
                if self.loss == "td_infonce":
                    critic_loss, logits = self._td_infonce_loss(data, phi, psi, random_goals)
                elif self.loss == "model_based":
                    # Maximum likelihood of each row's own future goal: a density needs no negatives (nor B x B logits).
                    critic_loss, logits = -self.critic.logits(phi, psi, pairwise=False).mean(), None
                else:
                    logits = self.critic.logits(phi, psi)
                    if self.loss in C_LEARNING_LOSSES:
                        critic_loss, weights = self._td_loss(data, logits, random_goals)
                        td_weights.append(weights.mean())
                    elif self.loss == "nce":
                        critic_loss = nce_loss(logits)
                    else:
                        critic_loss = infonce_loss(logits, self.logsumexp_coef, INFONCE_DIRECTIONS[self.loss])

                # Actor: maximise f(s, a ~ pi(s, g), g), with g another row's goal (random) or the row's own.
                rows, goal_index, weights = self._actor_batch(len(data.goals), data.goals.device)
                actor_states = {key: value[rows] for key, value in states.items()}
                actor_goals, goal_psi = data.goals[goal_index], psi.detach()
                # The state encoder is shared with the critic pass; the actor's loss must not train it.
                if self.policy.goal_conditioned_critic:
                    with th.no_grad():
                        actor_features = self.critic.state_features(self.policy.critic_input(actor_states, actor_goals))
                else:
                    actor_features = state_features.detach()[rows]
                actions_pi, log_prob = self.actor.action_log_prob_from_features(
                    self._actor_features(states, data.goals, rows, goal_index, state_features, goal_features)
                )
                phi_pi = self.critic.phi_from_features(actor_features, actions_pi)
                if self.loss == "td_infonce":
                    # Its code's actor loss: each row's goal classified among the batch's goals, a softmax over them.
                    q_matrix = self.critic.logits(phi_pi, goal_psi).min(dim=0).values
                    q_pi = -F.cross_entropy(q_matrix, goal_index, reduction="none")
                else:
                    q_pi = self.critic.logits(phi_pi, goal_psi[:, goal_index], pairwise=False).min(dim=0).values

                ent_coef = self.ent_coef_tensor if self.log_ent_coef is None else th.exp(self.log_ent_coef.detach())
                actor_loss = ent_coef * log_prob - q_pi
                if self.bc_coef > 0:
                    # The dataset's action under the same goal-conditioned distribution.
                    bc_loss = -self.actor.action_dist.log_prob(data.actions[rows])
                    actor_loss = self.bc_coef * bc_loss + (1 - self.bc_coef) * actor_loss
                actor_loss = (actor_loss * weights).sum() / weights.sum()

            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.actor.optimizer.zero_grad()
            # Only the actor's gradients: the critic is not trained through the actor loss.
            actor_loss.backward(inputs=actor_params)
            self.critic.optimizer.step()
            self.actor.optimizer.step()
            if self.critic_target is not None:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                # Running statistics (batch norm's, ImageCentering's) are copied, as SB3's SAC copies batch norm's.
                polyak_update(self._critic_running_stats, self._critic_target_running_stats, 1.0)

            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef_loss = -(self.log_ent_coef * (log_prob.detach() + self.target_entropy)).mean()
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()

            critic_losses.append(critic_loss.detach())
            actor_losses.append(actor_loss.detach())
            log_probs.append(log_prob.detach().mean())
            ent_coefs.append(ent_coef)

        self._n_updates += gradient_steps
        if kept:
            self.logger.record("train/relabel_kept_fraction", float(np.mean(kept)))
        if td_weights:
            self.logger.record("train/c_learning_weight", th.stack(td_weights).mean().item())
        if not critic_losses:
            return
        critic_loss_mean = th.stack(critic_losses).mean().item()
        if not np.isfinite(critic_loss_mean):
            raise FloatingPointError(
                f"The critic loss became {critic_loss_mean} after {self._n_updates} gradient steps: "
                "lower the learning rate, or normalise large observations (VecNormalize)."
            )
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/critic_loss", critic_loss_mean)
        self.logger.record("train/actor_loss", th.stack(actor_losses).mean().item())
        self.logger.record("train/entropy", -th.stack(log_probs).mean().item())
        self.logger.record("train/ent_coef", th.stack(ent_coefs).mean().item())
        if logits is None:  # the model-based critic: the last batch's matrix, for the same statistics
            with th.no_grad():
                logits = self.critic.logits(phi.detach(), psi)
        self._record_logits(logits.detach())

    def _train_behaviour_cloning(self, gradient_steps: int, batch_size: int) -> None:
        """
        Goal-conditioned behaviour cloning (``bc_coef=1``; the authors' ``use_gcbc``): the actor maximises
        ``log pi(a | s, g)`` of the buffer's actions under the goals ``_actor_batch`` gives each row (its own future
        goals with ``random_goal_fraction=0``, the ``GCBC`` preset). The critic is neither used nor trained.
        """
        assert self.replay_buffer is not None
        actor_losses = []
        for _ in range(gradient_steps):
            data = self._augment(self.replay_buffer.sample(batch_size, env=self._vec_normalize_env))
            with autocast(self.device, self.precision):
                states = self.policy.state(data.observations)
                rows, goal_index, weights = self._actor_batch(len(data.goals), data.goals.device)
                features = self._actor_features(states, data.goals, rows, goal_index, state_features=None, goal_features=None)
                distribution = self.actor.action_dist.proba_distribution(*self.actor.dist_params_from_features(features))
                log_prob = distribution.log_prob(data.actions[rows])
                actor_loss = -(log_prob * weights).sum() / weights.sum()
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()
            actor_losses.append(actor_loss.detach())
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/actor_loss", th.stack(actor_losses).mean().item())

    def _actor_batch(self, n_rows: int, device: th.device) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """
        The rows of the actor loss: each state with its own future goal or a random one (``random_goal_fraction``),
        or, with ``double_actor_batch``, both (own goals first). Row ``i``'s random goal is the goal of row ``i - 1``.

        :param n_rows: Rows of the batch
        :param device: Device of the batch
        :return: For each row of the actor loss, the index of its state in the batch, the index of its goal among
            the batch's goals, and its weight in the loss
        """
        rows = th.arange(n_rows, device=device)
        random = rows.roll(1)
        if self.double_actor_batch and 0.0 < self.random_goal_fraction < 1.0:
            fractions = th.tensor([1.0 - self.random_goal_fraction, self.random_goal_fraction], device=device)
            return rows.repeat(2), th.cat([rows, random]), fractions.repeat_interleave(n_rows)
        goal_index = random
        if self.random_goal_fraction < 1.0:
            use_random = th.rand(n_rows, device=self.device) < self.random_goal_fraction
            goal_index = th.where(use_random, random, rows)
        return rows, goal_index, th.ones(n_rows, device=device)

    def _actor_features(
        self,
        states: dict[str, th.Tensor],
        goals: th.Tensor,
        rows: th.Tensor,
        goal_index: th.Tensor,
        state_features: th.Tensor | None,
        goal_features: th.Tensor | None,
    ) -> th.Tensor:
        """
        The actor's input features of every row of the actor loss, each of the batch's states and goals encoded
        once (``_actor_batch`` repeats them): with ``actor_encoder="critic"`` the critic pass's features, detached;
        else each key's encoder of the actor's ``CombinedExtractor`` on the batch, then picked per row.

        :param states: The batch's state keys
        :param goals: The batch's goals
        :param rows: Each actor row's state (``_actor_batch``)
        :param goal_index: Each actor row's goal
        :param state_features: The critic's features of ``states`` (needed with ``actor_encoder="critic"`` only)
        :param goal_features: The critic's features of ``goals`` (the same)
        :return: ``(len(rows), features_dim)`` features
        """
        if self.policy.actor_encoder == "critic":
            assert state_features is not None and goal_features is not None
            return th.cat([state_features.detach()[rows], goal_features.detach()[goal_index]], dim=1)
        extractor = self.actor.features_extractor
        if not isinstance(extractor, CombinedExtractor):  # another extractor: the rows as they are
            actor_states = {key: value[rows] for key, value in states.items()}
            return self.actor.extract_features(self.policy.actor_input(actor_states, goals[goal_index]), extractor)
        observations = preprocess_obs(
            self.policy.actor_input(states, goals), self.actor.observation_space, normalize_images=self.actor.normalize_images
        )
        return th.cat(
            [
                encoder(observations[key])[goal_index if key == self.policy.goal_key else rows]
                for key, encoder in extractor.extractors.items()
            ],
            dim=1,
        )

    def _td_loss(
        self, data: GoalReplayBufferSamples, logits: th.Tensor, random_goals: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor]:
        """C-learning's loss (alone or with NCE) on the diagonal positives and one random goal per row, and its TD weights."""
        assert self.critic_target is not None and data.next_observations is not None
        with th.no_grad():
            next_states = self.policy.state(data.next_observations)
            next_actions, _ = self.actor.action_log_prob(self.policy.actor_input(next_states, random_goals))
            next_phi = self.critic_target.phi(next_states, next_actions)
            next_psi = self.critic_target.psi({self.policy.goal_key: random_goals})
            weights = c_learning_weights(self.critic_target.logits(next_phi, next_psi, pairwise=False))
        rows = th.arange(logits.shape[-1], device=logits.device)
        loss = c_learning_loss(
            logits.diagonal(dim1=1, dim2=2),
            logits[:, rows, rows.roll(1)],
            weights,
            self.gamma,
            add_mc=self.loss == "nce+c_learning",
        )
        return loss, weights

    def _td_infonce_loss(
        self, data: GoalReplayBufferSamples, phi: th.Tensor, psi: th.Tensor, random_goals: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor]:
        """
        TD InfoNCE's loss (``td_infonce_loss``): each row against the batch's next states and against its random
        goals, with the target critic's softmax at ``(s', a' ~ pi(s', g))`` over those goals as the soft labels;
        ``g`` is the row's random goal, which also conditions ``phi`` when the critic is goal-conditioned.

        :return: The loss and the logits against the next states (diagonal: each row's own next state)
        """
        assert self.critic_target is not None and data.next_observations is not None and data.next_goals is not None
        next_logits = self.critic.logits(phi, self.critic.psi({self.policy.goal_key: data.next_goals}))
        random_logits = self.critic.logits(phi, psi.roll(1, dims=1))
        with th.no_grad():
            next_states = self.policy.state(data.next_observations)
            next_actions, _ = self.actor.action_log_prob(self.policy.actor_input(next_states, random_goals))
            next_phi = self.critic_target.phi(self.policy.critic_input(next_states, random_goals), next_actions)
            next_psi = self.critic_target.psi({self.policy.goal_key: random_goals})
            target_logits = self.critic_target.logits(next_phi, next_psi).min(dim=0).values
        return td_infonce_loss(next_logits, random_logits, target_logits, self.gamma), next_logits

    def _filter_relabelled(self, data: GoalReplayBufferSamples) -> GoalReplayBufferSamples:
        """Keep the rows whose action is about as likely under the relabelled goal as under the commanded one."""
        if self.policy.goal_key not in data.observations:
            raise KeyError(
                f"Filtered relabeling compares with the commanded goal {self.policy.goal_key!r}, which this replay "
                "buffer does not return: start a new buffer (model.replay_buffer = None)."
            )
        states = self.policy.state(data.observations)
        with th.no_grad():
            relabelled = self.actor.log_prob(self.policy.actor_input(states, data.goals), data.actions)
            commanded = self.actor.log_prob(
                self.policy.actor_input(states, data.observations[self.policy.goal_key]), data.actions
            )
        keep = (relabelled - commanded).abs() <= self.relabel_epsilon
        return GoalReplayBufferSamples(
            observations={key: value[keep] for key, value in data.observations.items()},
            actions=data.actions[keep],
            goals=data.goals[keep],
            next_observations=None
            if data.next_observations is None
            else {k: v[keep] for k, v in data.next_observations.items()},
            next_goals=None if data.next_goals is None else data.next_goals[keep],
        )

    def _augment(self, data: GoalReplayBufferSamples) -> GoalReplayBufferSamples:
        """
        :param data: A training batch
        :return: The batch with ``random_shift`` applied to each image key of its observations (and next
            observations) and to image goals, each key and each sample with its own offsets (``image_shift``)
        """
        if self.image_shift == 0:
            return data
        spaces_ = self.observation_space.spaces  # type: ignore[attr-defined]

        def shift(observations: dict[str, th.Tensor] | None) -> dict[str, th.Tensor] | None:
            if observations is None:
                return None
            return {
                key: random_shift(value, self.image_shift) if is_image_space(spaces_[key]) else value
                for key, value in observations.items()
            }

        image_goals = is_image_space(spaces_[self.policy.goal_key])
        return data._replace(
            observations=shift(data.observations),
            next_observations=shift(data.next_observations),
            goals=random_shift(data.goals, self.image_shift) if image_goals else data.goals,
            next_goals=random_shift(data.next_goals, self.image_shift)
            if image_goals and data.next_goals is not None
            else data.next_goals,
        )

    def _record_logits(self, logits: th.Tensor) -> None:
        """Log how well the last batch's logits matrix separates positives from negatives."""
        for name, value in logit_separation(logits).items():
            self.logger.record(f"train/{name}", value)

    def learn(
        self: SelfContrastiveRL,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "ContrastiveRL",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfContrastiveRL:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def load_dataset(self, dataset: DatasetSource) -> None:
        """
        Add the episodes of an offline dataset to the replay buffer (built if needed), spread over its
        env columns. Actions are scaled to [-1, 1] as SB3 stores them.

        :param dataset: A ``.npz`` file of ``save_episodes_npz``, the id of a Minari dataset stored locally
            (under ``MINARI_DATASETS_PATH``; nothing is downloaded), a ``minari.MinariDataset``, or an
            iterable of episodes (objects with ``observations``: dict of ``T + 1``, and ``actions``: ``T``)
        """
        episodes = load_episodes(dataset)
        if not episodes:
            raise ValueError(f"The dataset {dataset} holds no episode.")
        for episode in episodes:
            check_episode(episode, self.observation_space, self.action_space)  # type: ignore[arg-type]
        self._setup_replay_buffer()
        assert self.replay_buffer is not None
        n_states = sum(len(episode.actions) + 1 for episode in episodes)
        if n_states > self.replay_buffer.buffer_size * self.replay_buffer.n_envs:
            raise ValueError(f"The dataset holds {n_states} states but the buffer only {self.buffer_size}: raise buffer_size.")
        for index, episode in enumerate(episodes):
            actions = self.policy.scale_action(np.clip(episode.actions, self.action_space.low, self.action_space.high))  # type: ignore[attr-defined]
            self.replay_buffer.add_episode(episode.observations, actions, env_idx=index % self.replay_buffer.n_envs)

    def learn_offline(
        self: SelfContrastiveRL,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1_000,
        tb_log_name: str = "ContrastiveRL_offline",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfContrastiveRL:
        """
        Train from the replay buffer's episodes only (see ``load_dataset``), with no env interaction.
        Here a timestep is one gradient step: callbacks (e.g. ``EvalCallback``) and logs count them.
        Calling ``learn`` afterwards goes on online (offline-to-online; set ``learning_starts`` low).

        :param total_timesteps: Number of gradient steps
        :param callback: Callback(s) called after every gradient step
        :param log_interval: Gradient steps between two log dumps
        :param tb_log_name: Name of the run for tensorboard
        :param reset_num_timesteps: Whether to count from zero
        :param progress_bar: Display a progress bar (tqdm and rich)
        :return: The trained model
        """
        if self.replay_buffer is None or self.replay_buffer.n_transitions == 0:
            raise ValueError("The replay buffer holds no finished episode: call model.load_dataset(...) before learn_offline.")
        if reset_num_timesteps:
            self.num_timesteps = 0
        start_step = self.num_timesteps
        total_timesteps += start_step
        self.start_time = time.time_ns()
        if not self._custom_logger:
            self._logger = configure_logger(self.verbose, self.tensorboard_log, tb_log_name, reset_num_timesteps)
        callbacks = callback if isinstance(callback, list) else [] if callback is None else [callback]
        callback = self._init_callback([*callbacks, *([GradientStepProgressBar()] if progress_bar else [])])
        callback.on_training_start(locals(), globals())
        chunk = max(self.gradient_steps, 1)
        continue_training = True
        while continue_training and self.num_timesteps < total_timesteps:
            steps = min(chunk, total_timesteps - self.num_timesteps)
            self._update_current_progress_remaining(self.num_timesteps, total_timesteps)
            self.train(gradient_steps=steps, batch_size=self.batch_size)
            for _ in range(steps):
                self.num_timesteps += 1
                continue_training = callback.on_step()
                if not continue_training:
                    break
            if self.num_timesteps // log_interval > (self.num_timesteps - steps) // log_interval or not continue_training:
                elapsed = max((time.time_ns() - self.start_time) / 1e9, 1e-9)
                self.logger.record("time/gradient_steps_per_second", int((self.num_timesteps - start_step) / elapsed))
                self.logger.record("time/time_elapsed", int(elapsed), exclude="tensorboard")
                self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
                self.logger.dump(step=self.num_timesteps)
        callback.on_training_end()
        return self

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: list[str] | None = None,
        include: list[str] | None = None,
    ) -> None:
        """
        SB3's ``save``, with the states of the random generators (``load`` restores them: with the replay buffer
        saved too and the same env going on, training after loading is the same as without the stop).

        :param path: Path to the file where the model is saved
        :param exclude: Parameters not to save, beyond the default ones
        :param include: Parameters to save that would be excluded by default
        """
        self.random_state = get_random_state(self.action_space)
        super().save(path, exclude, include)

    def load_replay_buffer(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        truncate_last_traj: bool = True,
    ) -> None:
        """
        Load a replay buffer saved with ``save_replay_buffer``.

        :param path: Path to the pickled replay buffer
        :param truncate_last_traj: If True, the unfinished episodes end at their last stored state
            (use it when the env will be reset); if False, the next steps continue them (use it only
            when the env goes on from where it was when the buffer was saved)
        """
        buffer = load_from_pkl(path, self.verbose)
        if not isinstance(buffer, EpisodicGoalBuffer):
            raise TypeError(f"{path} holds a {type(buffer).__name__}, not an EpisodicGoalBuffer saved by ContrastiveRL.")
        self._check_buffer_fits(buffer, path)
        if truncate_last_traj:
            buffer.truncate_last_trajectory()
        buffer.device = self.device
        self.replay_buffer = buffer

    def _check_buffer_fits(self, buffer: EpisodicGoalBuffer, path: Any) -> None:
        """Refuse a buffer that this model cannot train on, saying what differs."""
        shapes = {key: space.shape for key, space in self.observation_space.spaces.items()}  # type: ignore[attr-defined]
        buffer_shapes = {key: space.shape for key, space in buffer.observation_space.spaces.items()}
        required_keys = {*self.policy.state_keys, self.policy.goal_key}
        problems = [
            (buffer.gamma != self.gamma, f"samples goals with gamma={buffer.gamma}, the model has gamma={self.gamma}"),
            (
                (buffer.achieved_goal_key, buffer.desired_goal_key) != (self.policy.achieved_goal_key, self.policy.goal_key),
                f"has goal keys ({buffer.achieved_goal_key!r}, {buffer.desired_goal_key!r}), the model "
                f"({self.policy.achieved_goal_key!r}, {self.policy.goal_key!r})",
            ),
            (
                not required_keys <= set(buffer.observation_keys),
                f"returns the keys {buffer.observation_keys}, the model reads {sorted(required_keys)}",
            ),
            (
                buffer_shapes != shapes or buffer.action_dim != int(np.prod(self.action_space.shape)),  # type: ignore[arg-type]
                f"holds observations {buffer_shapes} and {buffer.action_dim}-d actions, the model's are {shapes} and "
                f"{self.action_space.shape}",
            ),
            (
                self.env is not None and buffer.n_envs != self.env.num_envs,
                f"holds the episodes of {buffer.n_envs} envs, the model's env has {self.env.num_envs if self.env else 0}",
            ),
        ]
        for differs, what in problems:
            if differs:
                raise ValueError(f"The replay buffer in {path} {what}: load a buffer saved by this configuration.")

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "actor",
            "critic",
            "critic_target",
            "_critic_running_stats",
            "_critic_target_running_stats",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts = ["policy", "actor.optimizer", "critic.optimizer"]
        if self.ent_coef_optimizer is not None:
            return [*state_dicts, "ent_coef_optimizer"], ["log_ent_coef"]
        return state_dicts, ["ent_coef_tensor"]
