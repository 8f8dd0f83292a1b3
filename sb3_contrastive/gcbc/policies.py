"""The policy of goal-conditioned behaviour cloning: the goal-conditioned actor alone."""

from typing import Any

from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule

from sb3_contrastive.common.policies import GoalConditionedPolicy


class GCBCPolicy(GoalConditionedPolicy):
    """
    ``GoalConditionedPolicy`` with no critic: the actor reads ``state_keys`` plus ``goal_key``.

    :param observation_space: Dict observation space of the goal-conditioned env
    :param action_space: Bounded Box action space
    :param lr_schedule: Learning rate schedule
    :param kwargs: ``GoalConditionedPolicy``'s other arguments (``net_arch``, ``state_keys``, ...)
    """

    def __init__(self, observation_space: spaces.Dict, action_space: spaces.Box, lr_schedule: Schedule, **kwargs: Any):
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)
        self._build(lr_schedule)


MultiInputPolicy = GCBCPolicy
