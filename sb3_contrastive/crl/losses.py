"""
The critic objectives: losses on a logits matrix ``L[n, i, j] = f_n(s_i, a_i, g_j)``, and ``CRITIC_LOSSES``, the
registry that ``ContrastiveRL(loss=...)`` reads.

Row ``i`` of the batch holds a transition and its positive (future) goal ``g_i`` on the diagonal; the
goals of the other rows are samples of the goal marginal ``p(g)`` and serve as negatives.
"""

from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch as th
import torch.nn.functional as F

from sb3_contrastive.common.buffers import GoalReplayBufferSamples

if TYPE_CHECKING:
    from sb3_contrastive.crl.crl import ContrastiveRL


def nce_loss(logits: th.Tensor) -> th.Tensor:
    """
    Binary NCE (the paper's default): binary cross-entropy of every entry against the identity.

    With one positive and ``B - 1`` negatives per row its optimum is
    ``f*(s, a, g) = log(p(s_t+ = g | s, a) / p(g)) - log(B - 1)``: the paper's ratio up to a constant
    that no action choice sees.

    :param logits: ``(n_critics, B, B)`` logits matrix
    :return: The mean loss over critics and all ``B^2`` entries
    """
    labels = th.eye(logits.shape[-1], device=logits.device).expand_as(logits)
    return F.binary_cross_entropy_with_logits(logits, labels)


def logit_separation(logits: th.Tensor) -> dict[str, float]:
    """
    How well a logits matrix tells each row's positive (the diagonal) from the other rows' goals.

    :param logits: ``(n_critics, B, B)`` logits matrix, positives on the diagonal
    :return: ``binary_accuracy``: share of the ``B^2`` entries on the right side of 0 (positives above,
        negatives below); ``categorical_accuracy``: share of rows whose largest logit is the positive (chance:
        ``1 / B``); ``logits_pos`` and ``logits_neg``: the mean positive and negative logit
    """
    batch_size = logits.shape[-1]
    eye = th.eye(batch_size, dtype=th.bool, device=logits.device)
    return {
        "binary_accuracy": ((logits > 0) == eye).float().mean().item(),
        "categorical_accuracy": (logits.argmax(dim=-1) == th.arange(batch_size, device=logits.device)).float().mean().item(),
        "logits_pos": logits.diagonal(dim1=-2, dim2=-1).mean().item(),
        "logits_neg": logits[..., ~eye].mean().item(),
    }


# The InfoNCE forms: softmax over the goals of each row (forward, the paper's CPC), over the
# state-actions of each column (backward), or the mean of both (symmetric).
INFONCE_DIRECTIONS = {"cpc": "forward", "cpc_backward": "backward", "cpc_symmetric": "symmetric"}


def infonce_loss(logits: th.Tensor, logsumexp_coef: float = 1e-2, direction: str = "forward") -> th.Tensor:
    """
    Contrastive RL (CPC), appendix C: softmax cross-entropy with the diagonal as the label, plus
    ``logsumexp_coef * logsumexp^2`` over the same axis, which pins the free constant of that form
    (``c(s, a)`` forward, ``c(g)`` backward).

    :param logits: ``(n_critics, B, B)`` logits matrix
    :param logsumexp_coef: Coefficient of the logsumexp regulariser (1e-2 in the paper)
    :param direction: ``"forward"`` (softmax over goals), ``"backward"`` (over state-actions) or ``"symmetric"``
    :return: The mean loss over critics and rows (or columns)
    """
    if direction == "backward":
        return infonce_loss(logits.transpose(1, 2), logsumexp_coef)
    if direction == "symmetric":
        return (infonce_loss(logits, logsumexp_coef) + infonce_loss(logits, logsumexp_coef, "backward")) / 2
    n_critics, batch_size, _ = logits.shape
    labels = th.arange(batch_size, device=logits.device).repeat(n_critics)
    flat = logits.reshape(n_critics * batch_size, batch_size)
    return F.cross_entropy(flat, labels) + logsumexp_coef * th.logsumexp(flat, dim=1).square().mean()


def c_learning_weights(next_logits: th.Tensor, clip: float = 20.0) -> th.Tensor:
    """
    Importance weights of C-learning's TD term: ``w = clip(p / (1 - p), 0, clip)`` with
    ``p = sigmoid(min_n f_target,n(s', a', g))``, i.e. ``exp(min_n f)`` capped at ``clip``.

    :param next_logits: ``(n_critics, B)`` target-critic logits at the next state, its policy action and the goal
    :param clip: Largest weight (20 in the paper)
    :return: ``(B,)`` weights, without gradient
    """
    return next_logits.detach().min(dim=0).values.clamp(max=float(np.log(clip))).exp()


def c_learning_loss(
    logits_pos: th.Tensor,
    logits_neg: th.Tensor,
    weights: th.Tensor,
    gamma: float,
    add_mc: bool = True,
) -> th.Tensor:
    """
    C-learning (Eysenbach et al., 2021), and NCE + C-learning (appendix D), on one positive and one
    random goal per row (no outer product: the TD target needs a next action per goal).

    ``add_mc=False`` (C-learning): ``(1 - gamma) BCE(f+, 1) + gamma w BCE(f-, 1) + BCE(f-, 0)``,
    with next-state positives. ``add_mc=True`` (NCE + C-learning): ``(2 - gamma) BCE(f+, 1) + gamma w
    BCE(f-, 1) + 2 BCE(f-, 0)``, with positives drawn from the mixture of the next state (weight
    ``(1 - gamma) / (2 - gamma)``) and the geometric future. Both have the optimum
    ``exp f* = p(s_t+ = g | s, a) / p(g)``, with no batch-size shift.

    :param logits_pos: ``(n_critics, B)`` logits of each row's positive goal
    :param logits_neg: ``(n_critics, B)`` logits of each row with a random goal
    :param weights: ``(B,)`` weights of the random goals from ``c_learning_weights``
    :param gamma: Discount factor
    :param add_mc: Whether to add the NCE (Monte Carlo) term
    :return: The mean loss over critics and rows
    """
    positive = F.softplus(-logits_pos)  # BCE against 1
    td_positive = gamma * weights * F.softplus(-logits_neg)
    negative = F.softplus(logits_neg)  # BCE against 0
    if add_mc:
        return ((2 - gamma) * positive + td_positive + 2 * negative).mean()
    return ((1 - gamma) * positive + td_positive + negative).mean()


def td_infonce_loss(next_logits: th.Tensor, random_logits: th.Tensor, target_logits: th.Tensor, gamma: float) -> th.Tensor:
    """
    TD InfoNCE (Zheng, Salakhutdinov and Eysenbach, ICLR 2024; its code's ``td_infonce/learning.py``): the
    forward InfoNCE of Monte Carlo contrastive RL with its positives split as the occupancy's Bellman
    equation splits them, ``p(s_t+ | s, a) = (1 - gamma) p(s_t+1 | s, a) + gamma E[p(s_t+ | s', a')]``:

    ``(1 - gamma) CE(next_logits, I) + gamma CE(random_logits, softmax(target_logits))``, both softmaxes over
    each row's columns. The soft labels are the target critic's softmax at ``(s', a' ~ pi(s', g))`` over the
    same random goals, so the goals of other rows are bootstrapped instead of sampled from the future.
    The optimum is ``f* = log p(s_t+ = g | s, a) / p(g) + c(s, a)``, as for forward InfoNCE.

    :param next_logits: ``(n_critics, B, B)`` logits of each row against the next states of all rows
        (the diagonal holds each row's own next state)
    :param random_logits: ``(n_critics, B, B)`` logits of each row against the batch's random goals
    :param target_logits: ``(B, B)`` target-critic logits at each row's next state and next action against the
        same random goals (the minimum over critics)
    :param gamma: Discount factor
    :return: The mean loss over critics and rows
    """
    n_critics, batch_size, _ = next_logits.shape
    labels = th.arange(batch_size, device=next_logits.device).repeat(n_critics)
    positive = F.cross_entropy(next_logits.reshape(n_critics * batch_size, batch_size), labels)
    soft_labels = th.softmax(target_logits.detach(), dim=-1).repeat(n_critics, 1)
    bootstrapped = F.cross_entropy(random_logits.reshape(n_critics * batch_size, batch_size), soft_labels)
    return (1 - gamma) * positive + gamma * bootstrapped


def td_target(model: "ContrastiveRL", data: GoalReplayBufferSamples, goals: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """
    The bootstrap of the TD objectives, shared by all of them: the target critic's representations at the next state
    and the policy's action there for ``goals``, ``a' ~ pi(. | s', g)``, and of ``goals`` themselves; no gradient.

    :param model: The algorithm (its policy, actor and target critic)
    :param data: A batch sampled with its next observations
    :param goals: One goal per row, which conditions ``a'`` (and ``phi`` when the critic is goal-conditioned)
    :return: ``(n_critics, B, d)`` target ``phi(s', a')`` and ``psi(goals)``
    """
    assert model.critic_target is not None and data.next_observations is not None
    with th.no_grad():
        next_states = model.policy.state(data.next_observations)
        next_actions, _ = model.actor.action_log_prob(model.policy.actor_input(next_states, goals))
        next_phi = model.critic_target.phi(model.policy.critic_input(next_states, goals), next_actions)
        next_psi = model.critic_target.psi({model.policy.goal_key: goals})
    return next_phi, next_psi


# What an objective computes from a batch, the critic's representations of its states and actions (phi) and of its
# goals (psi), and each row's random goal (the goal of the row before): the loss, the logits matrix whose
# separation is logged (None: the objective has none), and the scalars it logs under train/.
CriticLoss = Callable[
    ["ContrastiveRL", GoalReplayBufferSamples, th.Tensor, th.Tensor, th.Tensor],
    tuple[th.Tensor, th.Tensor | None, dict[str, th.Tensor]],
]


class CriticObjective(NamedTuple):
    """
    :param loss: The loss (``CriticLoss``)
    :param td: Whether it bootstraps from the next state: the batch carries next observations, and the critic a
        Polyak target and twin critics by default
    :param next_state_fraction: Share of the batch's positives that are next states (the rest geometric futures),
        given the discount
    """

    loss: CriticLoss
    td: bool = False
    next_state_fraction: Callable[[float], float] = lambda gamma: 0.0


def _nce(model: "ContrastiveRL", data: GoalReplayBufferSamples, phi: th.Tensor, psi: th.Tensor, random_goals: th.Tensor):
    logits = model.critic.logits(phi, psi)
    return nce_loss(logits), logits, {}


def _infonce(direction: str) -> CriticLoss:
    def loss(model: "ContrastiveRL", data: GoalReplayBufferSamples, phi: th.Tensor, psi: th.Tensor, random_goals: th.Tensor):
        logits = model.critic.logits(phi, psi)
        return infonce_loss(logits, model.logsumexp_coef, direction), logits, {}

    return loss


def _c_learning(add_mc: bool) -> CriticLoss:
    def loss(model: "ContrastiveRL", data: GoalReplayBufferSamples, phi: th.Tensor, psi: th.Tensor, random_goals: th.Tensor):
        assert model.critic_target is not None
        logits = model.critic.logits(phi, psi)
        weights = c_learning_weights(model.critic_target.logits(*td_target(model, data, random_goals), pairwise=False))
        rows = th.arange(logits.shape[-1], device=logits.device)
        loss = c_learning_loss(
            logits.diagonal(dim1=1, dim2=2), logits[:, rows, rows.roll(1)], weights, model.gamma, add_mc=add_mc
        )
        return loss, logits, {"c_learning_weight": weights.mean()}

    return loss


def _td_infonce(
    model: "ContrastiveRL", data: GoalReplayBufferSamples, phi: th.Tensor, psi: th.Tensor, random_goals: th.Tensor
):
    """Its logits matrix is against the next states (diagonal: each row's own next state)."""
    assert model.critic_target is not None and data.next_goals is not None
    next_logits = model.critic.logits(phi, model.critic.psi({model.policy.goal_key: data.next_goals}))
    random_logits = model.critic.logits(phi, psi.roll(1, dims=1))
    target_logits = model.critic_target.logits(*td_target(model, data, random_goals)).min(dim=0).values
    return td_infonce_loss(next_logits, random_logits, target_logits, model.gamma), next_logits, {}


def _model_based(
    model: "ContrastiveRL", data: GoalReplayBufferSamples, phi: th.Tensor, psi: th.Tensor, random_goals: th.Tensor
):
    # Maximum likelihood of each row's own future goal: a density needs no negatives (nor B x B logits).
    return -model.critic.logits(phi, psi, pairwise=False).mean(), None, {}


# Name -> objective, ContrastiveRL's ``loss``. nce+c_learning draws a (1 - gamma) / (2 - gamma) share of next-state
# positives (appendix D), c_learning only those.
CRITIC_LOSSES: dict[str, CriticObjective] = {
    "nce": CriticObjective(_nce),
    **{name: CriticObjective(_infonce(direction)) for name, direction in INFONCE_DIRECTIONS.items()},
    "nce+c_learning": CriticObjective(
        _c_learning(add_mc=True), td=True, next_state_fraction=lambda gamma: (1 - gamma) / (2 - gamma)
    ),
    "c_learning": CriticObjective(_c_learning(add_mc=False), td=True, next_state_fraction=lambda gamma: 1.0),
    "td_infonce": CriticObjective(_td_infonce, td=True),
    "model_based": CriticObjective(_model_based),
}
