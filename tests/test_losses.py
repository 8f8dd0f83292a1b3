"""Critic losses against values computed by hand."""

import math

import torch as th

from sb3_contrastive.common.losses import infonce_loss, nce_loss

LOGITS = th.tensor([[[1.0, -2.0], [0.5, 3.0]]])


def softplus(x: float) -> float:
    return math.log1p(math.exp(x))


def test_nce_loss_is_mean_binary_cross_entropy_against_identity():
    # Diagonal: -log sigmoid(x) = softplus(-x); off-diagonal: -log(1 - sigmoid(x)) = softplus(x).
    expected = (softplus(-1.0) + softplus(-2.0) + softplus(0.5) + softplus(-3.0)) / 4
    assert math.isclose(nce_loss(LOGITS).item(), expected, rel_tol=1e-6)


def test_nce_loss_averages_critics():
    twin = th.cat([LOGITS, th.zeros(1, 2, 2)])
    assert math.isclose(nce_loss(twin).item(), (nce_loss(LOGITS).item() + math.log(2)) / 2, rel_tol=1e-6)


def test_infonce_loss_is_softmax_cross_entropy_plus_logsumexp_penalty():
    lse = [math.log(math.exp(1.0) + math.exp(-2.0)), math.log(math.exp(0.5) + math.exp(3.0))]
    cross_entropy = ((lse[0] - 1.0) + (lse[1] - 3.0)) / 2
    penalty = (lse[0] ** 2 + lse[1] ** 2) / 2
    assert math.isclose(infonce_loss(LOGITS, 0.0).item(), cross_entropy, rel_tol=1e-6)
    assert math.isclose(infonce_loss(LOGITS, 0.01).item(), cross_entropy + 0.01 * penalty, rel_tol=1e-6)


def test_backward_and_symmetric_infonce():
    # Backward: softmax down each column (over state-actions), the diagonal still the label.
    lse = [math.log(math.exp(1.0) + math.exp(0.5)), math.log(math.exp(-2.0) + math.exp(3.0))]
    backward = ((lse[0] - 1.0) + (lse[1] - 3.0)) / 2 + 0.01 * (lse[0] ** 2 + lse[1] ** 2) / 2
    assert math.isclose(infonce_loss(LOGITS, 0.01, "backward").item(), backward, rel_tol=1e-6)
    symmetric = (infonce_loss(LOGITS, 0.01).item() + backward) / 2
    assert math.isclose(infonce_loss(LOGITS, 0.01, "symmetric").item(), symmetric, rel_tol=1e-6)


def test_losses_fall_as_positives_separate_from_negatives():
    sharp = th.tensor([[[5.0, -5.0], [-5.0, 5.0]]])
    assert nce_loss(sharp) < nce_loss(th.zeros(1, 2, 2))
    assert infonce_loss(sharp, 0.0) < infonce_loss(th.zeros(1, 2, 2), 0.0)
