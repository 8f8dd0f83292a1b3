"""Callbacks for training without env interaction."""

from stable_baselines3.common.callbacks import ProgressBarCallback


class GradientStepProgressBar(ProgressBarCallback):
    """SB3's progress bar, advanced by one per gradient step (offline training has no env steps)."""

    def _on_step(self) -> bool:
        self.pbar.update(1)
        return True
