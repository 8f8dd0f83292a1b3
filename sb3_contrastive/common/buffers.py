"""Episodic goal buffer: whole episodes, each state stored once, geometric future-goal sampling."""

import warnings
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer
from stable_baselines3.common.vec_env import VecNormalize


class GoalReplayBufferSamples(NamedTuple):
    """
    A batch of ``(s_t, a_t, g)`` triples.

    :param observations: the requested observation keys of ``s_t``
    :param actions: ``a_t``, scaled to [-1, 1]
    :param goals: the achieved goal of a strictly-future state ``s_{t+k}`` of the same episode
    :param next_observations: the observation keys of ``s_{t+1}``, when requested (TD objectives)
    :param next_goals: the achieved goal of ``s_{t+1}``, normalised as ``goals`` are, with ``next_observations``
    """

    observations: dict[str, th.Tensor]
    actions: th.Tensor
    goals: th.Tensor
    next_observations: dict[str, th.Tensor] | None = None
    next_goals: th.Tensor | None = None


# The buffer's arrays, besides the observations, that hold a row per stored state.
ROW_ARRAYS = ("actions", "episode_start", "episode_length", "goal_slot")


class EpisodicGoalBuffer(BaseBuffer):
    """
    Replay buffer of whole episodes for goal-conditioned contrastive RL.

    Each env owns a column of ``buffer_size // n_envs`` rows used as a ring. An episode of ``T``
    transitions occupies ``T + 1`` consecutive rows of its env's column: the ``T`` observations at
    which an action was taken, then the terminal observation (whose action slot is unused). No
    ``next_observations`` copy is kept and no reward is stored or recomputed.

    A sampled transition ``(s_t, a_t)`` is paired with the achieved goal of ``s_{t+k}``, where
    ``P(k) ∝ gamma^k`` for ``k = 1 .. T - t`` (strictly future, truncated at the episode's last state).
    Only finished episodes are sampled; an episode that the ring starts to overwrite is dropped whole.

    Three savings leave what ``sample`` returns unchanged:

    - floating-point keys are stored as ``float_dtype`` (float32: what the networks read), cast once at ``add``;
    - an achieved goal equal to another key (image tasks: the observation) is read from that key, not stored;
    - the desired goal is stored once per run of equal values (once per episode, unless a wrapper moves it),
      in a pool of goals that each row points into.

    The last two are checked at every step: an achieved goal that stops equalling its source from then on is
    stored on its own (with a warning), and a desired goal that changes starts a new run. Until the ring wraps,
    a pickle of the buffer (``save_replay_buffer``, a checkpoint) holds only the rows written so far.

    :param buffer_size: Max number of stored states (rows), over all envs
    :param observation_space: Dict observation space of the env
    :param action_space: Action space (actions are stored as given, i.e. scaled to [-1, 1] by SB3)
    :param device: PyTorch device of the sampled tensors
    :param n_envs: Number of parallel environments
    :param gamma: Discount of the geometric future-goal offset, in (0, 1)
    :param achieved_goal_key: Observation key whose future value becomes the goal
    :param desired_goal_key: Observation key whose ``VecNormalize`` statistics normalise the sampled goals
    :param observation_keys: Observation keys returned by ``sample`` (default: all keys)
    :param optimize_memory_usage: Unused; accepted for SB3 API compatibility (states are never stored twice)
    :param float_dtype: Storage dtype of floating-point keys (default float32, what the networks read; None:
        the observation space's)
    :param achieved_goal_source: Observation key that the achieved goal equals, read from it instead of being
        stored; ``"auto"`` (default) finds one at the first stored step (same shape, dtype and values); None
        stores the achieved goal
    :param goal_per_episode: Whether the desired goal is stored once per run of equal values instead of at
        every row
    """

    observation_space: spaces.Dict

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        gamma: float = 0.99,
        achieved_goal_key: str = "achieved_goal",
        desired_goal_key: str = "desired_goal",
        observation_keys: Sequence[str] | None = None,
        optimize_memory_usage: bool = False,
        float_dtype: np.dtype | str | None = np.float32,
        achieved_goal_source: str | None = "auto",
        goal_per_episode: bool = True,
    ):
        if not isinstance(observation_space, spaces.Dict):
            raise TypeError(f"EpisodicGoalBuffer needs a Dict observation space, got {observation_space}.")
        if not 0.0 < gamma < 1.0:
            raise ValueError(f"gamma must lie strictly between 0 and 1 for geometric goal sampling, got {gamma}.")
        for key in (achieved_goal_key, desired_goal_key, *(observation_keys or ())):
            if key not in observation_space.spaces:
                raise KeyError(f"Observation key {key!r} is not in the observation space {list(observation_space.spaces)}.")
        super().__init__(buffer_size, observation_space, action_space, device, n_envs=n_envs)
        self.buffer_size = max(buffer_size // n_envs, 1)
        self.gamma = gamma
        self.achieved_goal_key = achieved_goal_key
        self.desired_goal_key = desired_goal_key
        self.observation_keys = list(observation_keys or observation_space.spaces)
        self.float_dtype = None if float_dtype is None else np.dtype(float_dtype)
        self.goal_per_episode = goal_per_episode
        self._find_source = achieved_goal_source == "auto"
        self.achieved_goal_source = None if self._find_source else achieved_goal_source
        dtypes = {key: self._stored_dtype(space) for key, space in observation_space.spaces.items()}
        per_row = [key for key in observation_space.spaces if not (goal_per_episode and key == desired_goal_key)]
        if self.achieved_goal_source is not None:
            source = self.achieved_goal_source
            if source not in per_row or source == achieved_goal_key:
                raise KeyError(
                    f"achieved_goal_source {source!r} must be another observation key stored at every row, one of "
                    f"{[key for key in per_row if key != achieved_goal_key]}."
                )
            if (self.obs_shape[source], dtypes[source]) != (self.obs_shape[achieved_goal_key], dtypes[achieved_goal_key]):
                raise ValueError(
                    f"The achieved goal cannot be read from {source!r}: their shapes or dtypes differ "
                    "(use achieved_goal_source=None to store it)."
                )
            per_row.remove(achieved_goal_key)

        shape = (self.buffer_size, self.n_envs)
        self.observations = {key: np.zeros((*shape, *self.obs_shape[key]), dtype=dtypes[key]) for key in per_row}
        # Desired goals: a pool of distinct values, the slot each row reads, and each env's current slot.
        self.goal_pool = (
            np.zeros((max(64, 2 * self.n_envs), *self.obs_shape[desired_goal_key]), dtype=dtypes[desired_goal_key])
            if goal_per_episode
            else None
        )
        self.goal_slot = np.zeros(shape, dtype=np.int32) if goal_per_episode else None
        self.actions = np.zeros((*shape, self.action_dim), dtype=np.float32)
        # Row of the first state of the episode that owns the row.
        self.episode_start = np.zeros(shape, dtype=np.int32)
        # Transitions in the owning episode once it has finished; 0 while unfinished or dropped.
        self.episode_length = np.zeros(shape, dtype=np.int32)
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.episode_length[:] = 0
        self.column_pos = np.zeros(self.n_envs, dtype=np.int64)
        self.column_full = np.zeros(self.n_envs, dtype=bool)
        # States written so far in each env's unfinished episode.
        self.current_states = np.zeros(self.n_envs, dtype=np.int64)
        self.n_transitions = 0
        self.current_slot = np.full(self.n_envs, -1, dtype=np.int64)
        self.free_slots = np.arange(0 if self.goal_pool is None else len(self.goal_pool))

    def __getstate__(self) -> dict[str, Any]:
        # Until a column wraps, the rows past the furthest one written hold nothing, so a pickle (a checkpoint) keeps
        # the written rows only: a 1M-row image buffer 100k steps into a run pickles a tenth of its arrays.
        state = self.__dict__.copy()
        if not self.column_full.any():
            written = int(self.column_pos.max())
            state["observations"] = {key: value[:written] for key, value in self.observations.items()}
            for name in ROW_ARRAYS:
                if state[name] is not None:
                    state[name] = state[name][:written]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        # Buffers pickled before the lean layout store every key at every row, in the env's dtype.
        defaults = {"float_dtype": None, "goal_per_episode": False, "_find_source": False, "achieved_goal_source": None}
        self.__dict__.update({**defaults, "goal_pool": None, "goal_slot": None, **state})
        # The rows that __getstate__ left out, empty again.
        self.observations = {key: self._all_rows(value) for key, value in self.observations.items()}
        for name in ROW_ARRAYS:
            setattr(self, name, self._all_rows(getattr(self, name)))

    def _all_rows(self, rows: np.ndarray | None) -> np.ndarray | None:
        """:return: ``rows`` padded with zero rows to ``buffer_size`` rows"""
        if rows is None or len(rows) == self.buffer_size:
            return rows
        padded = np.zeros((self.buffer_size, *rows.shape[1:]), dtype=rows.dtype)
        padded[: len(rows)] = rows
        return padded

    def _stored_dtype(self, space: spaces.Space) -> np.dtype:
        dtype = np.dtype(space.dtype)
        return self.float_dtype if self.float_dtype is not None and np.issubdtype(dtype, np.floating) else dtype

    def get_observations(
        self, key: str, rows: np.ndarray | slice = slice(None), env_indices: np.ndarray | slice = slice(None)
    ) -> np.ndarray:
        """
        :param key: Observation key
        :param rows: Rows to read (default: all)
        :param env_indices: Env columns to read, paired with ``rows`` (default: all)
        :return: The stored values of ``key`` there, however the buffer stores it
        """
        if key in self.observations:
            return self.observations[key][rows, env_indices]
        if key == self.achieved_goal_key and self.achieved_goal_source is not None:
            return self.observations[self.achieved_goal_source][rows, env_indices]
        assert self.goal_pool is not None and self.goal_slot is not None
        return self.goal_pool[self.goal_slot[rows, env_indices]]

    def size(self) -> int:
        """
        :return: Number of stored states (rows in use), over all envs
        """
        return int(np.where(self.column_full, self.buffer_size, self.column_pos).sum())

    @property
    def nbytes(self) -> int:
        """
        :return: Bytes held by the buffer's arrays
        """
        arrays = [*self.observations.values(), self.actions, self.episode_start, self.episode_length]
        return sum(array.nbytes for array in [*arrays, self.goal_pool, self.goal_slot] if array is not None)

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """
        Store one step of every env. ``next_obs`` is only read for the envs whose episode ended
        (it then holds the terminal observation, as ``OffPolicyAlgorithm._store_transition`` passes it).

        :param obs: Observations at which the actions were taken
        :param next_obs: Observations after the step
        :param action: Actions taken, scaled to [-1, 1]
        :param reward: Unused: contrastive RL needs no reward
        :param done: Whether each env's episode ended (terminated or truncated)
        :param infos: Unused
        """
        action = np.asarray(action, dtype=np.float32).reshape(self.n_envs, self.action_dim)
        done_envs = np.flatnonzero(done)
        terminal_obs = {key: np.asarray(value)[done_envs] for key, value in next_obs.items()}
        _check_finite(obs, action)
        _check_finite(terminal_obs)
        self._write_states(obs, np.arange(self.n_envs), action)
        if len(done_envs) > 0:
            self._write_states(terminal_obs, done_envs)
            for env_idx in done_envs:
                self._end_episode(int(env_idx))

    def _write_states(self, obs: dict[str, np.ndarray], env_indices: np.ndarray, action: np.ndarray | None = None) -> None:
        rows = self.column_pos[env_indices]
        for env_idx, row in zip(env_indices, rows, strict=True):
            if self.episode_length[row, env_idx] > 0:
                self._drop_episode_from(int(row), int(env_idx))
        self._share_achieved_goal(obs)
        for key in self.observations:
            self.observations[key][rows, env_indices] = np.asarray(obs[key]).reshape(len(env_indices), *self.obs_shape[key])
        if self.goal_pool is not None and self.goal_slot is not None:
            goals = np.asarray(obs[self.desired_goal_key], dtype=self.goal_pool.dtype)
            slots = self.current_slot[env_indices]
            new = np.flatnonzero((slots < 0) | ~_rows_equal(self.goal_pool[slots], goals))
            if len(new) > 0:
                slots[new] = self._new_slots(len(new))
                self.goal_pool[slots[new]] = goals[new]
            self.current_slot[env_indices] = slots
            self.goal_slot[rows, env_indices] = slots
        self.actions[rows, env_indices] = 0.0 if action is None else action
        self.episode_start[rows, env_indices] = (rows - self.current_states[env_indices]) % self.buffer_size
        self.current_states[env_indices] += 1
        self.column_pos[env_indices] = (rows + 1) % self.buffer_size
        self.column_full[env_indices] |= rows + 1 == self.buffer_size

    def _share_achieved_goal(self, obs: dict[str, np.ndarray]) -> None:
        """Read the achieved goal from an equal key (found at the first step), or store it once they differ."""
        key, source = self.achieved_goal_key, self.achieved_goal_source
        if self._find_source:
            self._find_source = False
            shape, dtype = self.obs_shape[key], self.observations[key].dtype
            source = next(
                (
                    other
                    for other, array in self.observations.items()
                    if other not in (key, self.desired_goal_key)
                    and (self.obs_shape[other], array.dtype) == (shape, dtype)
                    and np.array_equal(obs[other], obs[key])
                ),
                None,
            )
            if source is not None:
                del self.observations[key]
                self.achieved_goal_source = source
        elif source is not None and not np.array_equal(obs[source], obs[key]):
            warnings.warn(
                f"The achieved goal no longer equals observation key {source!r}: it is stored on its own from now on, "
                f"which takes memory (pass achieved_goal_source=None to the buffer to store it from the start).",
                stacklevel=3,
            )
            self.observations[key] = self.observations[source].copy()
            self.achieved_goal_source = None

    def _new_slots(self, count: int) -> np.ndarray:
        """:return: ``count`` free slots of the goal pool, reclaiming the slots no stored row reads (or growing it)"""
        assert self.goal_pool is not None and self.goal_slot is not None
        if len(self.free_slots) < count:
            used_rows = np.arange(self.buffer_size)[:, None] < np.where(self.column_full, self.buffer_size, self.column_pos)
            # Each env's current slot is read by the row it last wrote, so it is live too.
            live = np.zeros(len(self.goal_pool), dtype=bool)
            live[self.goal_slot[used_rows]] = True
            self.free_slots = np.flatnonzero(~live)
            # Grow by an eighth when a sixteenth or less is free: the pool stays within ~1.14x the goals it holds.
            if len(self.free_slots) < max(count, len(self.goal_pool) // 16):
                extra = max(count, len(self.goal_pool) // 8)
                pool = self.goal_pool
                self.goal_pool = np.concatenate([pool, np.zeros((extra, *pool.shape[1:]), dtype=pool.dtype)])
                self.free_slots = np.concatenate([self.free_slots, np.arange(len(pool), len(self.goal_pool))])
        slots, self.free_slots = self.free_slots[:count], self.free_slots[count:]
        return slots

    def _rows_from(self, start: int, count: int) -> np.ndarray:
        return (start + np.arange(count)) % self.buffer_size

    def _drop_episode_from(self, row: int, env_idx: int) -> None:
        """Invalidate a finished episode that the ring is about to overwrite, from ``row`` to its end."""
        length = int(self.episode_length[row, env_idx])
        last_row = int(self.episode_start[row, env_idx]) + length
        self.episode_length[self._rows_from(row, (last_row - row) % self.buffer_size + 1), env_idx] = 0
        self.n_transitions -= length

    def _end_episode(self, env_idx: int) -> None:
        n_states = int(self.current_states[env_idx])
        if n_states > self.buffer_size:
            warnings.warn(
                f"An episode of {n_states} states does not fit in the {self.buffer_size} rows each env has: "
                "it was dropped. Increase buffer_size.",
                stacklevel=2,
            )
        elif n_states >= 2:
            start = (int(self.column_pos[env_idx]) - n_states) % self.buffer_size
            self.episode_length[self._rows_from(start, n_states), env_idx] = n_states - 1
            self.n_transitions += n_states - 1
        self.current_states[env_idx] = 0

    def add_episode(self, observations: dict[str, np.ndarray], actions: np.ndarray, env_idx: int = 0) -> None:
        """
        Store a whole finished episode at once (offline datasets), in the column of env ``env_idx``.
        An unfinished episode of that column ends first (``truncate_last_trajectory``).

        :param observations: Dict of ``T + 1`` observations (the last one is the final state)
        :param actions: The ``T`` actions, scaled to [-1, 1]
        :param env_idx: Column to write to
        """
        n_states = len(actions) + 1
        if n_states > self.buffer_size:
            raise ValueError(
                f"An episode of {n_states} states does not fit in the {self.buffer_size} rows each env has: "
                "increase buffer_size."
            )
        _check_finite(observations, actions)
        if self.current_states[env_idx] > 0:
            self._end_episode(env_idx)
        rows = self._rows_from(int(self.column_pos[env_idx]), n_states)
        for row in rows[self.episode_length[rows, env_idx] > 0]:
            if self.episode_length[row, env_idx] > 0:
                self._drop_episode_from(int(row), env_idx)
        self._share_achieved_goal(observations)
        for key in self.observations:
            self.observations[key][rows, env_idx] = observations[key].reshape(n_states, *self.obs_shape[key])
        if self.goal_pool is not None and self.goal_slot is not None:
            goals = np.asarray(observations[self.desired_goal_key], dtype=self.goal_pool.dtype)
            # A run of equal goals starts where the goal changes (and at the first state, unless it goes on
            # with the env's current goal).
            starts = np.ones(n_states, dtype=bool)
            starts[1:] = ~_rows_equal(goals[1:], goals[:-1])
            current = int(self.current_slot[env_idx])
            starts[0] = current < 0 or not _rows_equal(self.goal_pool[[current]], goals[:1])[0]
            slots = self._new_slots(int(starts.sum()))
            self.goal_pool[slots] = goals[starts]
            # Each state's run: 0 is the env's current goal, i the i-th new run.
            self.goal_slot[rows, env_idx] = np.concatenate([[current], slots])[np.cumsum(starts)]
            self.current_slot[env_idx] = self.goal_slot[rows[-1], env_idx]
        self.actions[rows[:-1], env_idx] = np.asarray(actions, dtype=np.float32).reshape(n_states - 1, self.action_dim)
        self.actions[rows[-1], env_idx] = 0.0
        self.episode_start[rows, env_idx] = rows[0]
        self.current_states[env_idx] = n_states
        self.column_pos[env_idx] = (rows[-1] + 1) % self.buffer_size
        self.column_full[env_idx] |= bool(rows[0] + n_states >= self.buffer_size)
        self._end_episode(env_idx)

    def truncate_last_trajectory(self) -> None:
        """
        End every unfinished episode at its last stored state (that state's action is dropped), so
        that it can be sampled and is not continued by the observations of a different episode.
        Call it before an env is reset mid-episode, e.g. when training resumes after loading.
        """
        for env_idx in np.flatnonzero(self.current_states):
            self._end_episode(int(env_idx))

    def _valid(self, rows: np.ndarray, env_indices: np.ndarray) -> np.ndarray:
        length = self.episode_length[rows, env_indices]
        offset = (rows - self.episode_start[rows, env_indices]) % self.buffer_size
        return (length > 0) & (offset < length)

    def _sample_transitions(self, batch_size: int) -> tuple[np.ndarray, np.ndarray]:
        """Uniform sample of stored transitions, by rejection from the filled rows of all columns."""
        if self.n_transitions <= 0:
            raise RuntimeError(
                "The replay buffer holds no finished episode yet: collect at least one whole episode "
                "(e.g. raise learning_starts above the episode length) before sampling."
            )
        n_rows = int(self.buffer_size if self.column_full.any() else self.column_pos.max())
        acceptance = self.n_transitions / (n_rows * self.n_envs)
        rows_out, envs_out = [], []
        missing = batch_size
        while missing > 0:
            n_candidates = int(missing / acceptance * 1.1) + 16
            rows = np.random.randint(0, n_rows, size=n_candidates)
            env_indices = np.random.randint(0, self.n_envs, size=n_candidates)
            keep = np.flatnonzero(self._valid(rows, env_indices))[:missing]
            rows_out.append(rows[keep])
            envs_out.append(env_indices[keep])
            missing -= len(keep)
        return np.concatenate(rows_out), np.concatenate(envs_out)

    def _sample_grouped_transitions(self, batch_size: int, per_episode: int) -> tuple[np.ndarray, np.ndarray]:
        """
        ``batch_size // per_episode`` episodes (rounded up), each drawn with probability proportional to its
        transitions, and ``per_episode`` transitions of each, uniform over the episode and in shuffled order: each
        transition is a uniform draw of the buffer, as from ``_sample_transitions``, but groups share an episode.
        """
        n_groups = -(-batch_size // per_episode)
        rows, env_indices = self._sample_transitions(n_groups)
        starts = self.episode_start[rows, env_indices]
        lengths = self.episode_length[rows, env_indices]
        positions = (np.random.random((n_groups, per_episode)) * lengths[:, None]).astype(np.int64)
        order = np.random.permutation(n_groups * per_episode)[:batch_size]
        grouped_rows = ((starts[:, None] + positions) % self.buffer_size).ravel()
        return grouped_rows[order], np.repeat(env_indices, per_episode)[order]

    def sample_future_offsets(self, rows: np.ndarray, env_indices: np.ndarray, next_state_fraction: float = 0.0) -> np.ndarray:
        """
        :param rows: Rows of valid transitions
        :param env_indices: Their env columns
        :param next_state_fraction: Probability that the offset is 1 (the next state) instead of geometric
        :return: Offsets ``k >= 1`` with ``P(k) ∝ gamma^k``, truncated at each episode's last state,
            mixed with ``k = 1`` in proportion ``next_state_fraction``
        """
        position = (rows - self.episode_start[rows, env_indices]) % self.buffer_size
        horizon = self.episode_length[rows, env_indices] - position
        uniform = np.random.random(len(rows)) * -np.expm1(horizon * np.log(self.gamma))
        offsets = np.clip(np.ceil(np.log1p(-uniform) / np.log(self.gamma)), 1, horizon).astype(np.int64)
        if next_state_fraction > 0.0:
            offsets[np.random.random(len(rows)) < next_state_fraction] = 1
        return offsets

    def sample(  # type: ignore[override]
        self,
        batch_size: int,
        env: VecNormalize | None = None,
        next_state_fraction: float = 0.0,
        next_observations: bool = False,
        transitions_per_episode: int = 1,
    ) -> GoalReplayBufferSamples:
        """
        :param batch_size: Number of ``(s_t, a_t, g)`` triples
        :param env: ``VecNormalize`` wrapper whose statistics normalise the observations and goals
        :param next_state_fraction: Fraction of goals taken from the next state rather than from the
            geometric future (1.0 for C-learning, ``(1 - gamma) / (2 - gamma)`` for NCE + C-learning)
        :param next_observations: Whether to also return ``s_{t+1}`` (the row after ``s_t``: no copy is stored)
            and its achieved goal
        :param transitions_per_episode: 1: independent transitions (so nearly always of different episodes); k > 1:
            the batch holds ``batch_size / k`` episodes and ``k`` transitions of each, in shuffled order. Each
            transition is uniform over the buffer either way
        :return: The batch, as tensors on the buffer's device
        """
        if transitions_per_episode > 1:
            rows, env_indices = self._sample_grouped_transitions(batch_size, transitions_per_episode)
        else:
            rows, env_indices = self._sample_transitions(batch_size)
        goal_rows = (rows + self.sample_future_offsets(rows, env_indices, next_state_fraction)) % self.buffer_size
        next_rows = (rows + 1) % self.buffer_size
        return GoalReplayBufferSamples(
            observations=self._observations_at(rows, env_indices, env),
            actions=self._to_torch(self.actions[rows, env_indices]),
            goals=self._goals_at(goal_rows, env_indices, env),
            next_observations=self._observations_at(next_rows, env_indices, env) if next_observations else None,
            next_goals=self._goals_at(next_rows, env_indices, env) if next_observations else None,
        )

    def _goals_at(self, rows: np.ndarray, env_indices: np.ndarray, env: VecNormalize | None) -> th.Tensor:
        """:return: the achieved goals of these rows, normalised (if ``env`` is) as the commanded goals are"""
        goals = self.get_observations(self.achieved_goal_key, rows, env_indices)
        if env is not None and env.norm_obs:
            goals = _normalize(env, self.desired_goal_key, goals)
        return self._to_torch(goals)

    def _observations_at(self, rows: np.ndarray, env_indices: np.ndarray, env: VecNormalize | None) -> dict[str, th.Tensor]:
        observations = {key: self.get_observations(key, rows, env_indices) for key in self.observation_keys}
        if env is not None and env.norm_obs:
            observations = {key: _normalize(env, key, value) for key, value in observations.items()}
        return {key: self._to_torch(value) for key, value in observations.items()}

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> Any:
        raise NotImplementedError("EpisodicGoalBuffer samples whole episodes: call sample().")

    def _to_torch(self, array: np.ndarray) -> th.Tensor:
        dtype = th.float32 if np.issubdtype(array.dtype, np.floating) else None
        return th.as_tensor(array, dtype=dtype, device=self.device)


def _rows_equal(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:return: for each index of the first axis, whether ``a`` and ``b`` are equal there"""
    return np.all((a == b).reshape(len(a), -1), axis=1)


def _normalize(env: VecNormalize, key: str, value: np.ndarray) -> np.ndarray:
    if env.norm_obs_keys is not None and key in env.norm_obs_keys:
        return env._normalize_obs(value, env.obs_rms[key])  # type: ignore[index]
    return value


def _check_finite(obs: dict[str, np.ndarray], action: np.ndarray | None = None) -> None:
    for key, value in obs.items():
        value = np.asarray(value)
        if np.issubdtype(value.dtype, np.floating) and not np.isfinite(value).all():
            raise ValueError(
                f"The env returned NaN or inf in observation key {key!r}: fix the env "
                "(wrap it with stable_baselines3.common.vec_env.VecCheckNan to find the step) before storing it."
            )
    if action is not None and not np.isfinite(action).all():
        raise ValueError("An action holds NaN or inf: the policy diverged; lower the learning rate or check the inputs.")
