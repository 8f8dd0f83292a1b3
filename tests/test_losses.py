"""Critic losses against values computed by hand."""

import math

import torch as th

from sb3_contrastive.crl.losses import c_learning_loss, c_learning_weights, infonce_loss, logit_separation, nce_loss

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


def test_c_learning_weights_are_clipped_odds_of_the_pessimistic_critic():
    # Odds p / (1 - p) of sigmoid(x) are exp(x); the min over the twin critics is used; clip at 20.
    next_logits = th.tensor([[0.0, 1.0, 5.0, -30.0], [0.5, -1.0, 4.0, 2.0]])
    expected = [1.0, math.exp(-1.0), 20.0, math.exp(-30.0)]
    weights = c_learning_weights(next_logits.requires_grad_(True))
    assert not weights.requires_grad
    for got, want in zip(weights.tolist(), expected, strict=True):
        assert math.isclose(got, want, rel_tol=1e-5)


def test_c_learning_losses_by_hand():
    gamma, pos, neg, w = 0.9, 1.0, -0.5, 3.0
    logits_pos, logits_neg, weights = th.tensor([[pos]]), th.tensor([[neg]]), th.tensor([w])
    # C-learning: (1 - gamma) BCE(f+, 1) + gamma w BCE(f-, 1) + BCE(f-, 0).
    td = (1 - gamma) * softplus(-pos) + gamma * w * softplus(-neg) + softplus(neg)
    assert math.isclose(c_learning_loss(logits_pos, logits_neg, weights, gamma, add_mc=False).item(), td, rel_tol=1e-6)
    # NCE + C-learning (appendix D): (2 - gamma) BCE(f+, 1) + gamma w BCE(f-, 1) + 2 BCE(f-, 0).
    mixed = (2 - gamma) * softplus(-pos) + gamma * w * softplus(-neg) + 2 * softplus(neg)
    assert math.isclose(c_learning_loss(logits_pos, logits_neg, weights, gamma, add_mc=True).item(), mixed, rel_tol=1e-6)


def test_c_learning_optimum_is_the_bellman_ratio():
    """
    For one cell, the minimiser of the library's TD loss has odds ((1 - gamma) p_next + gamma w p_g) / p_g: the
    cell's logit is the positive of 3 rows in 10 (p_next) and the random goal of 1 in 10 (p_g); the other
    slots hold constants, which pass no gradient to it.
    """
    gamma, w = 0.8, 2.0
    n_pos, n_neg, n_rows = 3, 1, 10
    f = th.zeros(1, requires_grad=True)
    other = th.zeros(1)
    optimizer = th.optim.Adam([f], lr=0.05)
    for _ in range(3000):
        logits_pos = th.cat([f.expand(n_pos), other.expand(n_rows - n_pos)])[None]
        logits_neg = th.cat([other.expand(n_rows - n_neg), f.expand(n_neg)])[None]
        weights = th.full((n_rows,), w)
        loss = c_learning_loss(logits_pos, logits_neg, weights, gamma, add_mc=False)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    p_next, p_g = n_pos / n_rows, n_neg / n_rows
    expected = math.log(((1 - gamma) * p_next + gamma * w * p_g) / p_g)
    assert math.isclose(f.item(), expected, abs_tol=1e-3)
    # Without the TD term the optimum would lie far from there: the tolerance tells the two apart.
    assert abs(expected - math.log((1 - gamma) * p_next / p_g)) > 1.0


def test_logit_separation_scores_positives_on_the_diagonal_over_every_critic():
    # Critic 1 separates both rows (its 0.5 negative is on the wrong side of 0); critic 2 ranks both rows wrong.
    logits = th.cat([LOGITS, th.tensor([[[-1.0, 0.0], [2.0, 1.0]]])])
    keys = ("binary_accuracy", "categorical_accuracy", "logits_pos", "logits_neg")
    assert logit_separation(LOGITS) == dict(zip(keys, (0.75, 1.0, 2.0, -0.75), strict=True))
    assert logit_separation(logits) == dict(zip(keys, (5 / 8, 0.5, 1.0, 0.125), strict=True))
