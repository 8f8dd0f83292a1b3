"""Checkpoints that a killed process can resume from: model, replay buffer, VecNormalize and run state together."""

import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

LATEST = "latest"  # the file naming the newest complete checkpoint folder


class ResumableCheckpoint(BaseCallback):
    """
    Every ``save_freq`` env steps, write ``step_<n>/`` under ``save_path`` with the model zip, the replay
    buffer (``replay_buffer.pkl``, with its unfinished episodes as they are), the ``VecNormalize``
    statistics (``vecnormalize.pkl``, if the env has them) and ``state.json`` (the step count and
    ``extra_state()``), then point ``latest`` at it and delete the older folders. ``latest`` is replaced
    atomically once the folder is complete, so a process killed at any moment leaves the previous complete
    checkpoint; ``load_checkpoint`` restores one.

    :param save_freq: Env steps (over all envs) between two checkpoints
    :param save_path: Folder of the checkpoints
    :param extra_state: Returns JSON-serialisable state saved with each checkpoint (e.g. evaluation history)
    :param verbose: Verbosity level: 1 prints each checkpoint
    """

    def __init__(
        self, save_freq: int, save_path: str | Path, extra_state: Callable[[], dict[str, Any]] | None = None, verbose: int = 0
    ):
        super().__init__(verbose)
        if save_freq <= 0:
            raise ValueError(f"save_freq must be a positive number of env steps, got {save_freq}.")
        self.save_freq = save_freq
        self.save_path = Path(save_path)
        self.extra_state = extra_state
        self._last_saved = 0

    def _on_training_start(self) -> None:
        self._last_saved = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last_saved >= self.save_freq:
            self.save()
        return True

    def save(self) -> Path:
        """
        :return: The folder of the checkpoint just written
        """
        self._last_saved = self.num_timesteps
        folder = self.save_path / f"step_{self.num_timesteps}"
        shutil.rmtree(folder, ignore_errors=True)  # a folder left half-written by a killed process
        folder.mkdir(parents=True)
        self.model.save(folder / "model")
        if getattr(self.model, "replay_buffer", None) is not None:
            self.model.save_replay_buffer(folder / "replay_buffer")  # type: ignore[attr-defined]
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is not None:
            vec_normalize.save(str(folder / "vecnormalize.pkl"))
        state = {"num_timesteps": self.num_timesteps, **(self.extra_state() if self.extra_state else {})}
        (folder / "state.json").write_text(json.dumps(state))
        pointer = self.save_path / f"{LATEST}.tmp"
        pointer.write_text(folder.name)
        os.replace(pointer, self.save_path / LATEST)  # atomic: the checkpoint counts from here on
        for old in self.save_path.glob("step_*"):
            if old != folder:
                shutil.rmtree(old, ignore_errors=True)
        if self.verbose:
            print(f"Checkpoint at {self.num_timesteps} env steps: {folder}")
        return folder


def latest_checkpoint(save_path: str | Path) -> Path | None:
    """
    :param save_path: Folder of ``ResumableCheckpoint``'s checkpoints
    :return: The newest complete checkpoint folder, or None if none was completed
    """
    pointer = Path(save_path) / LATEST
    return Path(save_path) / pointer.read_text().strip() if pointer.exists() else None


def load_checkpoint(
    algorithm_class: type[BaseAlgorithm], folder: str | Path, env: Any, **kwargs: Any
) -> tuple[BaseAlgorithm, dict[str, Any]]:
    """
    Restore a ``ResumableCheckpoint``: the model on ``env`` with its replay buffer and step count, and the
    ``VecNormalize`` statistics into ``env`` (if it is a ``VecNormalize``). Episodes that were unfinished at
    the checkpoint end at their last stored state, so that the reset env does not continue them.
    Continue with ``model.learn(remaining, reset_num_timesteps=False)``.

    :param algorithm_class: The class that saved the model
    :param folder: A checkpoint folder (``latest_checkpoint``)
    :param env: The new env, built as the one of the run
    :param kwargs: Passed to ``algorithm_class.load``
    :return: The model and the checkpoint's state (``num_timesteps`` and the ``extra_state``)
    """
    folder = Path(folder)
    if isinstance(env, VecNormalize) and (folder / "vecnormalize.pkl").exists():
        saved = VecNormalize.load(str(folder / "vecnormalize.pkl"), env.venv)
        env.obs_rms, env.ret_rms = saved.obs_rms, saved.ret_rms
    model = algorithm_class.load(folder / "model", env=env, **kwargs)
    if (folder / "replay_buffer.pkl").exists():
        model.load_replay_buffer(folder / "replay_buffer.pkl", truncate_last_traj=True)  # type: ignore[attr-defined]
    return model, json.loads((folder / "state.json").read_text())
