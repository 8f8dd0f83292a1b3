"""Proposition 1: on a tabular chain with a fixed policy, the critic recovers the occupancy ratio."""

import numpy as np
import pytest
import torch as th
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.utils import ConstantSchedule

from sb3_contrastive import ContrastiveRL
from tests.goal_envs import ImageRingEnv, RingEnv

GAMMA, BATCH = 0.5, 256
# 20,000 transitions leave the rarest (s, a, g) cells (ratio 0.18) with ~70 positives each, so their
# log-ratio carries ~0.15 of sampling noise: the bounds are on the mean and the worst cell.
MEAN_TOL, MAX_TOL = 0.15, 0.5
# The image model's band means are probabilities, each cell fit from ~2,000 transitions of its (s, a): measured at
# batch 64 and SHORT's steps over seeds 0-2, mean error <= 0.024 and worst cell <= 0.070. The bounds leave room for
# other seeds and still reject the action-blind occupancy (0.10 away on average).
IMAGE_MEAN_TOL, IMAGE_MAX_TOL = 0.04, 0.12
SHORT = (1_000, 750)  # enough gradient steps for every objective but binary NCE (see train_critic)


def true_log_ratio(env: RingEnv, goal_marginal: np.ndarray | None = None, gamma: float = GAMMA) -> np.ndarray:
    """
    ``log p(s_t+ = g | s, a) / p(g)`` for the uniform random policy, indexed ``[direction, s, g]``
    with the strictly-future occupancy ``(1 - gamma) sum_k gamma^(k-1) p(s_{t+k} = g | s, a)``.

    :param goal_marginal: ``p(g)``; the default, uniform, is that of a uniform start on a doubly stochastic chain
    :param gamma: Discount factor
    """
    plus, minus = env.transition_matrix(+1), env.transition_matrix(-1)
    future = (1 - gamma) * np.linalg.inv(np.eye(env.n_states) - gamma * (plus + minus) / 2)
    occupancy = np.stack([plus @ future, minus @ future])
    marginal = np.full(env.n_states, 1 / env.n_states) if goal_marginal is None else goal_marginal
    return np.log(occupancy / marginal)


def learned_logits(model: ContrastiveRL, n_states: int, condition: int = 0) -> np.ndarray:
    """:param condition: The state whose one-hot goal conditions a goal-conditioned ``phi`` (TD InfoNCE's)"""
    eye = th.eye(n_states)
    out = np.zeros((2, n_states, n_states))
    with th.no_grad():
        for index, action in enumerate((0.5, -0.5)):
            inputs = {"observation": eye, "desired_goal": eye[[condition] * n_states]}
            phi = model.critic.phi(inputs, th.full((n_states, 1), action))
            psi = model.critic.psi({"desired_goal": eye})
            out[index] = model.critic.logits(phi, psi).mean(0).numpy()
    return out


def train_critic(
    loss: str,
    env: RingEnv | None = None,
    n_transitions: int = 20_000,
    steps: tuple[int, int] = (2_000, 1_500),
    gamma: float = GAMMA,
    seed: int = 0,
    batch_size: int = BATCH,
    **kwargs,
) -> tuple[ContrastiveRL, RingEnv]:
    """
    :param steps: Gradient steps at the learning rate 1e-3, then at 1e-4. Binary NCE needs the default (measured
        at (1_500, 1_000): mean error 0.68); the other objectives are well inside the bounds at (1_000, 750), over
        seeds 0-2: mean error <= 0.08 (bound 0.15), worst cell <= 0.25 (bound 0.5).
    :param batch_size: Batch of every gradient step (the contrastive objectives' logit shifts are read at ``BATCH``)
    """
    env = RingEnv() if env is None else env
    model = ContrastiveRL(
        "MultiInputPolicy",
        TimeLimit(env, max_episode_steps=100),
        learning_rate=1e-3,
        gamma=gamma,
        batch_size=batch_size,
        learning_starts=10**9,  # every action uniform: the fixed behaviour policy whose occupancy we know
        loss=loss,
        seed=seed,
        device="cpu",
        **{"policy_kwargs": dict(net_arch=[64, 64], repr_dim=16), **kwargs},
    )
    model.learn(n_transitions)
    model.train(gradient_steps=steps[0], batch_size=batch_size)
    model.lr_schedule = ConstantSchedule(1e-4)  # anneal, so that the critic settles at the optimum
    model.train(gradient_steps=steps[1], batch_size=batch_size)
    return model, env


@pytest.mark.slow
def test_nce_critic_recovers_occupancy_ratio():
    model, env = train_critic("nce")
    # Binary NCE with one positive and B - 1 negatives per row: exp f* = ratio / (B - 1).
    error = np.abs(learned_logits(model, env.n_states) + np.log(BATCH - 1) - true_log_ratio(env))
    assert error.mean() < MEAN_TOL and error.max() < MAX_TOL, np.round(error, 2)


@pytest.mark.slow
def test_cpc_critic_recovers_occupancy_ratio_up_to_row_constant():
    model, env = train_critic("cpc", steps=SHORT)
    logits, truth = learned_logits(model, env.n_states), true_log_ratio(env)
    centred = np.abs((logits - logits.mean(-1, keepdims=True)) - (truth - truth.mean(-1, keepdims=True)))
    assert centred.mean() < MEAN_TOL and centred.max() < MAX_TOL, np.round(centred, 2)
    # The logsumexp^2 regulariser pins the per-row constant: logsumexp over B goals ~ 0, so f ~ log ratio - log B.
    error = np.abs(logits + np.log(BATCH) - truth)
    assert error.mean() < MEAN_TOL and error.max() < MAX_TOL, np.round(error, 2)


@pytest.mark.slow
def test_backward_cpc_critic_recovers_occupancy_ratio_up_to_goal_constant():
    # Softmax over state-actions: f* = log p(s, a | g) / p(s, a) + c(g) = log ratio + c(g).
    model, env = train_critic("cpc_backward", steps=SHORT)
    logits, truth = learned_logits(model, env.n_states), true_log_ratio(env)
    centred = np.abs((logits - logits.mean((0, 1), keepdims=True)) - (truth - truth.mean((0, 1), keepdims=True)))
    assert centred.mean() < MEAN_TOL and centred.max() < MAX_TOL, np.round(centred, 2)


@pytest.mark.slow
@pytest.mark.parametrize("loss", ["nce+c_learning", "c_learning"])
def test_td_critics_recover_occupancy_ratio(loss):
    """
    The TD objectives evaluate the actor (a' ~ pi(s', g)): a large fixed entropy coefficient holds it at the
    maximum-entropy, symmetric policy, so that it moves either way with probability 1/2 like the data. One
    positive and one random goal per row, equally weighted at the optimum: exp f* = ratio, with no shift.
    """
    model, env = train_critic(loss, steps=SHORT, ent_coef=100.0)
    error = np.abs(learned_logits(model, env.n_states) - true_log_ratio(env))
    assert error.mean() < MEAN_TOL and error.max() < MAX_TOL, np.round(error, 2)


@pytest.mark.slow
def test_td_infonce_critic_recovers_occupancy_ratio_up_to_row_constant():
    """
    TD InfoNCE bootstraps the future from the next state (a' ~ pi(s', g), the symmetric policy as above) and,
    like forward InfoNCE with no regulariser, leaves a free constant per row: f* = log ratio + c(s, a, g). Its
    phi reads a goal, which the random policy ignores, so every conditioning goal gets the same ratio. At
    gamma 0.8, so that the next-state and bootstrapped terms weigh differently (at 0.5 they weigh the same).
    """
    gamma = 0.8
    model, env = train_critic("td_infonce", steps=SHORT, ent_coef=100.0, gamma=gamma)
    assert model.policy.goal_conditioned_critic and model.policy.n_critics == 2
    truth = true_log_ratio(env, gamma=gamma)
    # The bounds tell this discount's ratio from the one of the weights swapped (an effective discount of 0.2).
    other = true_log_ratio(env, gamma=1 - gamma)
    assert np.abs((other - other.mean(-1, keepdims=True)) - (truth - truth.mean(-1, keepdims=True))).mean() > MEAN_TOL
    for condition in range(env.n_states):
        logits = learned_logits(model, env.n_states, condition)
        centred = np.abs((logits - logits.mean(-1, keepdims=True)) - (truth - truth.mean(-1, keepdims=True)))
        assert centred.mean() < MEAN_TOL and centred.max() < MAX_TOL, (condition, np.round(centred, 2))


@pytest.mark.slow
def test_nce_critic_divides_by_a_non_uniform_goal_marginal():
    """
    A chain whose states are not equally likely (each moves with its own probability; starts drawn from the
    stationary distribution, so every state's marginal is that distribution): the negatives, other rows'
    goals, follow p(g), and the critic's ratio divides by it.
    """
    env = RingEnv(move_prob=[0.8, 0.4, 0.6, 0.3, 0.7])
    marginal = env.stationary_distribution()
    env.start_probs = marginal
    assert marginal.max() / marginal.min() > 2
    # Twice the transitions; the rarest cells are still rarer than on the uniform chain (~60 positives, occupancy
    # 0.02), so the worst cell gets a wider bound than MAX_TOL; the mean keeps MEAN_TOL.
    model, env = train_critic("nce", env, n_transitions=40_000)
    logits = learned_logits(model, env.n_states) + np.log(BATCH - 1)
    error = np.abs(logits - true_log_ratio(env, marginal))
    assert error.mean() < MEAN_TOL and error.max() < 0.75, np.round(error, 2)
    # Dividing by a uniform p(g) instead is rejected by the same bounds.
    assert np.abs(logits - true_log_ratio(env)).mean() > MEAN_TOL


def future_mass(model: ContrastiveRL, n_states: int, n_samples: int = 20_000) -> np.ndarray:
    """
    ``[direction, s, g]``: the share of samples of the model-based critic's density at ``(s, a)`` that lie nearest to
    state ``g``'s one-hot vector (the mixture is continuous; the chain's future is on its states)
    """
    eye = th.eye(n_states)
    out = np.zeros((2, n_states, n_states))
    with th.no_grad():
        for index, action in enumerate((0.5, -0.5)):
            phi = model.critic.phi({"observation": eye}, th.full((n_states, 1), action))[0]
            samples = model.critic.density(phi).sample((n_samples,))  # (n_samples, s, goal)
            nearest = th.cdist(samples.reshape(-1, n_states), eye).argmin(-1).reshape(n_samples, n_states)
            out[index] = np.stack(
                [np.bincount(nearest[:, s].numpy(), minlength=n_states) / n_samples for s in range(n_states)]
            )
    return out


@pytest.mark.slow
def test_model_based_density_recovers_discounted_future_distribution():
    """
    The model-based baseline fits ``p(s_t+ | s, a)`` itself, by maximum likelihood of the future goals: its samples,
    each read as its nearest state, follow the strictly-future occupancy, the ratio's numerator. Measured at the
    default steps and a floor of 0.135, seeds 0-2: mean error <= 0.09, worst cell <= 0.28. The occupancy of the
    random policy, which averages the two actions, is rejected by the same bounds, so the model tells the actions apart.
    """
    # A floor on the components' std of a tenth of the one-hot goals' distance (FutureStateModel's min_std).
    model, env = train_critic("model_based", policy_kwargs=dict(net_arch=[64, 64], density_min_std=np.sqrt(2) / 10))
    log_occupancy = true_log_ratio(env) + np.log(1 / env.n_states)  # the ratio times the uniform marginal
    error = np.abs(np.log(future_mass(model, env.n_states)) - log_occupancy)
    assert error.mean() < MEAN_TOL and error.max() < MAX_TOL, np.round(error, 2)
    action_blind = np.log(np.exp(log_occupancy).mean(0, keepdims=True))
    assert np.abs(action_blind - log_occupancy).mean() > MEAN_TOL


@pytest.mark.slow
def test_model_based_image_decoder_draws_the_discounted_future_image():
    """
    With image goals the model-based baseline's Gaussian pixels fit, by maximum likelihood, the mean of the future
    images: on the image ring each band's mean is its state's strictly-future occupancy, and the columns that no
    state lights stay dark. The random policy's occupancy, which averages the two actions, is rejected by the bounds.
    """
    # A decoder of the paper's shape at a few channels, and a smaller batch: the transposed convolutions are slow on CPU.
    policy_kwargs = dict(net_arch=[64, 64], repr_dim=16, decoder_channels=(32, 16, 8, 4))
    model, env = train_critic("model_based", ImageRingEnv(), steps=SHORT, batch_size=64, policy_kwargs=policy_kwargs)
    occupancy = np.exp(true_log_ratio(env)) / env.n_states
    drawn = np.zeros_like(occupancy)
    with th.no_grad():
        for index, action in enumerate((0.5, -0.5)):
            phi = model.critic.phi({"observation": th.eye(env.n_states)}, th.full((env.n_states, 1), action))
            images = model.critic.mean_goal(phi)[0].permute(0, 2, 3, 1).numpy()  # channels last, as the env draws
            drawn[index] = env.band_means(images)
            assert images[:, :, env.BAND * env.n_states :].mean() < 0.05  # measured <= 0.014
    error = np.abs(drawn - occupancy)
    assert error.mean() < IMAGE_MEAN_TOL and error.max() < IMAGE_MAX_TOL, np.round(error, 3)
    action_blind = occupancy.mean(0, keepdims=True)
    assert np.abs(action_blind - occupancy).mean() > IMAGE_MEAN_TOL


def test_tolerance_tells_the_ratio_from_other_occupancies():
    """The bounds above reject an untrained critic and the occupancy of a wrong goal law."""
    env = RingEnv()
    model = ContrastiveRL("MultiInputPolicy", TimeLimit(env, 100), policy_kwargs=dict(net_arch=[64, 64], repr_dim=16), seed=0)
    # Whatever constant it is off by: the untrained logits' shape is not the ratio's.
    untrained = learned_logits(model, env.n_states) - true_log_ratio(env)
    assert np.abs(untrained - untrained.mean()).mean() > MEAN_TOL
    # Counting the current state as its own future (k >= 0) is the classic off-by-one.
    plus, minus = env.transition_matrix(+1), env.transition_matrix(-1)
    resolvent = np.linalg.inv(np.eye(env.n_states) - GAMMA * (plus + minus) / 2)
    with_current = [(1 - GAMMA) * (np.eye(env.n_states) + GAMMA * move @ resolvent) for move in (plus, minus)]
    off_by_one = np.log(np.stack(with_current) * env.n_states)
    assert np.abs(off_by_one - true_log_ratio(env)).mean() > MEAN_TOL
