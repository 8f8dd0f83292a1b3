"""The off-policy machinery of the goal-conditioned algorithms here: whole episodes in, goals and actor rows out."""

import io
import pathlib
import time
import warnings
from typing import Any, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.base_class import maybe_make_env
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.save_util import load_from_pkl
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, RolloutReturn, Schedule, TrainFreq
from stable_baselines3.common.utils import configure_logger
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from sb3_contrastive.common.augmentations import random_shift
from sb3_contrastive.common.buffers import EpisodicGoalBuffer, GoalReplayBufferSamples
from sb3_contrastive.common.callbacks import GradientStepProgressBar
from sb3_contrastive.common.datasets import DatasetSource, check_episode, load_episodes
from sb3_contrastive.common.precision import PRECISIONS
from sb3_contrastive.common.random_state import get_random_state
from sb3_contrastive.common.spaces import check_goal_env_spaces

SelfGoalOffPolicyAlgorithm = TypeVar("SelfGoalOffPolicyAlgorithm", bound="GoalOffPolicyAlgorithm")


class StepInFlight(VecEnvWrapper):
    """
    An env whose next step can be sent ahead (``send``): the next ``step`` then only collects it (its actions must be
    the ones sent); other steps go through as usual. Built while no step is in flight (``VecEnv`` reads the envs'
    attributes when it is made).

    :param venv: The env
    """

    def __init__(self, venv: VecEnv):
        super().__init__(venv)
        self.sent: np.ndarray | None = None

    def send(self, actions: np.ndarray) -> None:
        """:param actions: The actions of the next step, sent now"""
        self.venv.step_async(actions)
        self.sent = actions

    def step_async(self, actions: np.ndarray) -> None:
        if self.sent is None:
            self.venv.step_async(actions)
            return
        assert np.array_equal(actions, self.sent), "the step in flight was sent with other actions"
        self.sent = None

    def step_wait(self) -> VecEnvStepReturn:
        return self.venv.step_wait()

    def reset(self) -> VecEnvObs:
        return self.venv.reset()


class GoalOffPolicyAlgorithm(OffPolicyAlgorithm):
    """
    SB3's ``OffPolicyAlgorithm`` for goal-conditioned envs with Dict observations, trained on an ``EpisodicGoalBuffer``
    (whole episodes, geometric future goals): offline data (``load_dataset``, ``learn_offline``), saves that carry the
    random generators' states, and the batches' image shifts and actor rows. The policy names its keys
    (``state_keys``, ``goal_key``, ``achieved_goal_key``) and has an ``actor``.

    :param policy: The policy model to use
    :param env: The goal-conditioned environment (None for loading trained models)
    :param learning_rate: Adam learning rate (can be a function of the remaining progress)
    :param buffer_size: Size of the replay buffer, in stored states
    :param learning_starts: How many random-action steps to collect before learning starts
    :param batch_size: Minibatch size of each gradient update
    :param gamma: The discount factor of the future-goal distribution
    :param train_freq: Collect this many steps per env between two training phases (or a tuple of frequency and unit)
    :param gradient_steps: Gradient steps of each training phase (-1: as many as env steps collected)
    :param random_goal_fraction: Fraction of the actor's goals that are random goals (the goals of other transitions
        of the batch); the rest are the transitions' own future goals
    :param double_actor_batch: If True, the actor sees every row twice, with its own future goal and with a random
        goal, the halves weighted ``1 - random_goal_fraction`` and ``random_goal_fraction``; if False, each row gets
        one goal, random with probability ``random_goal_fraction``
    :param image_shift: DrQ's augmentation: every image of a training batch is shifted by its own random offset of up
        to ``image_shift`` pixels, the border replicated (0: off)
    :param precision: Arithmetic of the gradient updates: ``"float32"``, or ``"bfloat16"`` mixed precision (the
        matmuls and convolutions in bfloat16, convolution weights channels-last; weights and losses in float32)
    :param step_envs_while_training: If True, the first env step of each rollout is sent (``step_async``) before the
        training phase and collected (``step_wait``) after it, its actions chosen by the policy before those updates,
        as in an actor-learner split: with envs in worker processes (``SubprocVecEnv``) physics and gradient steps
        run at the same time. The updates per env step are unchanged. False (SB3's loop): step, then train
    :param replay_buffer_class: Replay buffer class (an ``EpisodicGoalBuffer`` subclass)
    :param replay_buffer_kwargs: Keyword arguments of the replay buffer
    :param policy_kwargs: Keyword arguments of the policy
    :param stats_window_size: Window size for the rollout logging, in episodes
    :param tensorboard_log: The log location for tensorboard (if None, no logging)
    :param verbose: Verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run
    :param supported_action_spaces: The action spaces supported by the algorithm
    """

    replay_buffer: EpisodicGoalBuffer | None  # type: ignore[assignment]

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule,
        buffer_size: int,
        learning_starts: int,
        batch_size: int,
        gamma: float,
        train_freq: int | tuple[int, str],
        gradient_steps: int,
        random_goal_fraction: float,
        double_actor_batch: bool,
        image_shift: int,
        precision: str = "float32",
        step_envs_while_training: bool = False,
        replay_buffer_class: type[EpisodicGoalBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        supported_action_spaces: tuple[type, ...] | None = None,
    ):
        if env is not None:
            env = maybe_make_env(env, verbose)
            # Before SB3's own checks, so that a wrong env gets the goal-specific message.
            key_kwargs = ("state_keys", "goal_key", "achieved_goal_key")
            check_goal_env_spaces(
                env.observation_space,
                env.action_space,
                **{k: v for k, v in (policy_kwargs or {}).items() if k in key_kwargs},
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
            supported_action_spaces=supported_action_spaces,
            support_multi_env=True,
        )
        self.random_goal_fraction = random_goal_fraction
        self.double_actor_batch = double_actor_batch
        self.image_shift = image_shift
        self.precision = precision
        self.step_envs_while_training = step_envs_while_training
        # The actions (for the env, for the buffer) of a step sent to the envs and not yet collected, and the wrapper
        # of the training env that sent it.
        self._step_in_flight: tuple[np.ndarray, np.ndarray] | None = None
        self._sender: StepInFlight | None = None
        # The random generators' states when the model was saved; loading restores them, so that training
        # goes on as if it had not stopped.
        self.random_state: dict[str, Any] | None = None

    def _check_batch_settings(self) -> None:
        """Refuse actor-row, augmentation and precision settings out of their range, saying which."""
        if self.precision not in PRECISIONS:
            raise ValueError(f"Unknown precision {self.precision!r}: choose one of {PRECISIONS}.")
        if not 0.0 <= self.random_goal_fraction <= 1.0:
            raise ValueError(f"random_goal_fraction must lie in [0, 1], got {self.random_goal_fraction}.")
        if not (isinstance(self.image_shift, int) and self.image_shift >= 0):
            raise ValueError(f"image_shift is a number of pixels: an int >= 0 (0: no augmentation), got {self.image_shift!r}.")

    def _make_policy(self) -> None:
        """The policy of ``policy_class`` and ``policy_kwargs``, on the device, its convolutions channels-last in bfloat16."""
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space, self.action_space, self.lr_schedule, **self.policy_kwargs
        )
        self.policy = self.policy.to(self.device)
        if self.precision == "bfloat16":  # oneDNN's and cuDNN's fast bfloat16 convolutions are channels-last
            self.policy = self.policy.to(memory_format=th.channels_last)  # type: ignore[call-overload]

    def _setup_replay_buffer(self) -> None:
        if self.replay_buffer is not None:
            return
        buffer_class = self.replay_buffer_class or EpisodicGoalBuffer
        if not issubclass(buffer_class, EpisodicGoalBuffer):
            raise TypeError(
                f"{type(self).__name__} samples whole episodes: replay_buffer_class must subclass EpisodicGoalBuffer, "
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
        if self._step_in_flight is not None and self.env is not None and (reset_num_timesteps or self._last_obs is None):
            self.env.step_wait()  # a step left in flight by an interrupted learn: collected, then reset away
            self._step_in_flight = None
            if self._sender is not None:
                self._sender.sent = None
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

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """
        SB3's ``collect_rollouts``; with ``step_envs_while_training``, its first step is the one sent at the end of
        the rollout before, and at its end the next rollout's first step is sent before the training phase.
        """
        if self.step_envs_while_training and (self._sender is None or self._sender.venv is not env):
            assert self._step_in_flight is None
            if isinstance(env.unwrapped, DummyVecEnv):
                warnings.warn(
                    "step_envs_while_training overlaps nothing with a DummyVecEnv, whose envs step in this process when "
                    "their step is collected: give the model a SubprocVecEnv (rl-zoo: --vec-env subproc).",
                    stacklevel=2,
                )
            self._sender = StepInFlight(env)
        rollout = super().collect_rollouts(
            self._sender if self.step_envs_while_training else env,
            callback,
            train_freq,
            replay_buffer,
            action_noise,
            learning_starts,
            log_interval,
        )
        if self._sender is not None and rollout.continue_training and self.num_timesteps < self._total_timesteps:
            self._step_in_flight = super()._sample_action(learning_starts, action_noise, env.num_envs)
            self._sender.send(self._step_in_flight[0])
        return rollout

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        if self._step_in_flight is not None:  # the actions of the step already sent
            sent, self._step_in_flight = self._step_in_flight, None
            return sent
        return super()._sample_action(learning_starts, action_noise, n_envs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_step_in_flight", "_sender"]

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

    def _filter_relabelled(self, data: GoalReplayBufferSamples, epsilon: float) -> GoalReplayBufferSamples:
        """
        Filtered relabeling (Sec. 4.5 of the paper): keep the rows whose action is about as likely under the relabelled
        goal as under the commanded one, ``|log pi(a | s, g) - log pi(a | s, g_commanded)| <= epsilon``.
        """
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
        keep = (relabelled - commanded).abs() <= epsilon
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
        self: SelfGoalOffPolicyAlgorithm,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1_000,
        tb_log_name: str = "offline",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfGoalOffPolicyAlgorithm:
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
            raise TypeError(
                f"{path} holds a {type(buffer).__name__}, not an EpisodicGoalBuffer saved by {type(self).__name__}."
            )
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
