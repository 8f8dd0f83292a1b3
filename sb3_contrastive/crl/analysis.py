"""The paper's representation analyses (appendix F): linear probe, t-SNE, and transfer of the towers."""

import os
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.utils import obs_as_tensor

from sb3_contrastive.crl.crl import ContrastiveRL

TOWERS = {"phi": ("phi_extractor", "phi_heads"), "psi": ("psi_extractor", "psi_heads")}


def _tensors(
    model: OffPolicyAlgorithm, observations: dict[str, np.ndarray], actions: np.ndarray | None
) -> tuple[Any, th.Tensor]:
    obs = obs_as_tensor({key: np.asarray(value) for key, value in observations.items()}, model.device)
    n = len(next(iter(observations.values())))
    action_dim = int(np.prod(model.action_space.shape))  # type: ignore[arg-type]
    actions = np.zeros((n, action_dim), dtype=np.float32) if actions is None else np.asarray(actions, dtype=np.float32)
    return obs, th.as_tensor(actions, device=model.device)


def critic_features(
    model: OffPolicyAlgorithm, observations: dict[str, np.ndarray], actions: np.ndarray | None = None
) -> np.ndarray:
    """
    Frozen critic representations of ``(s, a, g)``, for probes and embeddings.

    For ContrastiveRL: ``[phi(s, a), psi(g), phi(s, a) * psi(g)]`` of the first critic (the critic is
    linear in the last block). For SAC / TD3 (with HER): the last hidden layer of their first Q-network,
    whose input already holds the goal.

    :param model: A ContrastiveRL, SAC or TD3 model
    :param observations: Dict of observation arrays (the env's keys, batch first), goals under the goal key
    :param actions: Actions scaled to [-1, 1] (default: zeros, as in the paper's Fig. 16)
    :return: ``(N, dim)`` features
    """
    obs, actions_tensor = _tensors(model, observations, actions)
    model.policy.set_training_mode(False)
    with th.no_grad():
        if isinstance(model, ContrastiveRL):
            phi = model.critic.phi(obs, actions_tensor)[0]
            psi = model.critic.psi({model.policy.goal_key: obs[model.policy.goal_key]})[0]
            features = th.cat([phi, psi, phi * psi], dim=1)
        else:
            critic = model.critic  # type: ignore[attr-defined]
            inputs = th.cat([critic.extract_features(obs, critic.features_extractor), actions_tensor], dim=1)
            features = critic.q_networks[0][:-1](inputs)
    return features.cpu().numpy()


def gradient_similarity(
    model: ContrastiveRL,
    observations: dict[str, np.ndarray],
    actions: np.ndarray | None = None,
    with_respect_to: str = "state",
) -> np.ndarray:
    """
    The paper's Fig. 17: cosine similarities between the critic's gradients at one input and different others.

    ``with_respect_to="state"`` (appendix F's definition): the gradients ``d f(s, a, g_j) / d s`` of the first
    critic at the first row's state and action and at every row's goal ``g_j``; ``"goal"`` (the figure's caption):
    ``d f(s_i, a_i, g) / d g`` at the first row's goal and every row's state. Images are differentiated as the
    networks read them (scaled to [0, 1]). Low similarities mean that an update at one goal (or state) barely
    moves the critic's values at the others.

    :param model: A ContrastiveRL model
    :param observations: Dict of ``(N, ...)`` observation arrays (goals under the goal key)
    :param actions: ``(N, dim)`` actions scaled to [-1, 1] (default: zeros, as in the paper's Fig. 16)
    :param with_respect_to: ``"state"`` or ``"goal"``
    :return: ``(N, N)`` cosine similarities of the flattened gradients
    """
    if with_respect_to not in ("state", "goal"):
        raise ValueError(f"with_respect_to is 'state' or 'goal', got {with_respect_to!r}.")
    obs, actions_tensor = _tensors(model, observations, actions)
    n = len(actions_tensor)
    policy, goal_key = model.policy, model.policy.goal_key
    # The input held at the first row's value, one copy per row (each row's gradient flows to its own copy).
    held = policy.state_keys if with_respect_to == "state" else [goal_key]
    inputs = {key: obs[key].float() for key in [*policy.state_keys, goal_key]}
    for key in held:
        inputs[key] = inputs[key][:1].repeat(n, *[1] * (inputs[key].ndim - 1)).requires_grad_(True)
    if with_respect_to == "state":
        actions_tensor = actions_tensor[:1].repeat(n, 1)
    policy.set_training_mode(False)
    phi = model.critic.phi(policy.critic_input(policy.state(inputs), inputs[goal_key]), actions_tensor)
    logits = model.critic.logits(phi, model.critic.psi({goal_key: inputs[goal_key]}), pairwise=False)[0]
    gradients = th.autograd.grad(logits.sum(), [inputs[key] for key in held])
    flat = th.cat([gradient.reshape(n, -1) for gradient in gradients], dim=1)
    flat = flat / flat.norm(dim=1, keepdim=True).clamp_min(1e-12)
    return (flat @ flat.T).detach().cpu().numpy()


def linear_probe(
    features: np.ndarray, targets: np.ndarray, test_fraction: float = 0.25, ridge: float = 1e-3, seed: int = 0
) -> dict[str, float]:
    """
    Fit ``targets ~ features @ w + b`` by ridge regression on a random split, score it on the rest (F.1).

    :param features: ``(N, dim)`` frozen features
    :param targets: ``(N,)`` quantities to predict (e.g. shortest-path distances to the goal)
    :param test_fraction: Share of the rows held out
    :param ridge: L2 penalty of the weights (features are standardised first)
    :param seed: Seed of the split
    :return: ``r2`` and ``mse`` on the held-out rows
    """
    features, targets = np.asarray(features, dtype=np.float64), np.asarray(targets, dtype=np.float64)
    order = np.random.default_rng(seed).permutation(len(targets))
    n_test = max(int(len(targets) * test_fraction), 1)
    test, train = order[:n_test], order[n_test:]
    mean, std = features[train].mean(0), features[train].std(0) + 1e-8
    design = np.column_stack([(features - mean) / std, np.ones(len(features))])
    penalty = ridge * len(train) * np.eye(design.shape[1])
    penalty[-1, -1] = 0.0  # no penalty on the bias
    weights = np.linalg.solve(design[train].T @ design[train] + penalty, design[train].T @ targets[train])
    errors = design[test] @ weights - targets[test]
    mse = float(np.mean(errors**2))
    return {"r2": 1.0 - mse / float(np.var(targets[test])), "mse": mse}


def tsne_embedding(features: np.ndarray, perplexity: float = 30.0, seed: int = 0) -> np.ndarray:
    """
    :param features: ``(N, dim)`` features (e.g. ``phi`` over a grid of maze positions, F.6)
    :param perplexity: t-SNE perplexity (below N)
    :param seed: Seed of the embedding
    :return: ``(N, 2)`` t-SNE embedding (scikit-learn's)
    """
    from sklearn.manifold import TSNE

    return TSNE(n_components=2, perplexity=min(perplexity, len(features) - 1), random_state=seed, init="pca").fit_transform(
        features
    )


def transfer_representations(
    model: ContrastiveRL, source: ContrastiveRL | str | os.PathLike, towers: tuple[str, ...] = ("phi", "psi")
) -> None:
    """
    Initialise a model's critic towers from another model (F.4: representation transfer). The target
    critic, if any, is set to the same weights; optimiser states are left as they are.

    :param model: The model to initialise
    :param source: A trained ContrastiveRL, or the path of its zip
    :param towers: Which towers to copy: ``"phi"`` (state-action) and/or ``"psi"`` (goal)
    """
    source_model = source if isinstance(source, ContrastiveRL) else ContrastiveRL.load(source, device=model.device)
    for tower in towers:
        if tower not in TOWERS:
            raise ValueError(f"Unknown tower {tower!r}: choose among {tuple(TOWERS)}.")
        for part in TOWERS[tower]:
            state = getattr(source_model.critic, part).state_dict()
            for critic in (model.critic, model.critic_target):
                if critic is None:
                    continue
                try:
                    getattr(critic, part).load_state_dict(state)
                except RuntimeError as error:
                    lines = [line.strip() for line in error.args[0].splitlines()]
                    causes = [line for line in lines if line.startswith(("size mismatch", "Missing", "Unexpected"))]
                    reason = (causes or lines)[0]
                    raise ValueError(
                        f"The {tower} tower of the source does not fit this model ({reason}): "
                        "both need the same observation spaces, net_arch, repr_dim and n_critics."
                    ) from error
