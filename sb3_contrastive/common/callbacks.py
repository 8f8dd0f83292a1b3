"""Callbacks: a progress bar for training without env interaction, and a wall-clock budget."""

import time

from stable_baselines3.common.callbacks import BaseCallback, ProgressBarCallback


class GradientStepProgressBar(ProgressBarCallback):
    """SB3's progress bar, advanced by one per gradient step (offline training has no env steps)."""

    def _on_step(self) -> bool:
        self.pbar.update(1)
        return True


class WallClockBudget(BaseCallback):
    """
    Stop training once ``seconds`` of wall-clock time have passed since ``learn`` started, so that agents
    of different speeds can be compared at equal time.

    :param seconds: The budget
    :param verbose: Verbosity level: 1 prints when the budget stops training
    """

    def __init__(self, seconds: float, verbose: int = 0):
        super().__init__(verbose)
        if seconds <= 0:
            raise ValueError(f"The wall-clock budget must be positive, got {seconds} s.")
        self.seconds = seconds
        self.start = 0.0

    def _on_training_start(self) -> None:
        self.start = time.perf_counter()

    def _on_step(self) -> bool:
        if time.perf_counter() - self.start < self.seconds:
            return True
        if self.verbose:
            print(f"Wall-clock budget of {self.seconds:.0f} s reached after {self.num_timesteps} env steps.")
        return False
