"""ContrastiveRL behaves as an SB3 off-policy algorithm: vec envs, wrappers, callbacks, loggers, seeding."""

import numpy as np
import pandas as pd
import pytest
import torch as th
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

from sb3_contrastive import ContrastiveRL
from sb3_contrastive.envs import PointReachEnv
from tests.conftest import FAST, make_point_env


@pytest.mark.parametrize("n_envs", [1, 2])
def test_learn_with_dummy_vec_env(n_envs):
    env = DummyVecEnv([make_point_env] * n_envs)
    model = ContrastiveRL("MultiInputPolicy", env, **FAST).learn(300)
    assert model.num_timesteps >= 300 and model._n_updates > 0
    # Episodes of both envs interleave in the buffer; every env's column holds finished episodes.
    assert (model.replay_buffer.episode_length.max(axis=0) == 20).all()


def test_learn_with_subproc_vec_env():
    env = make_vec_env(
        PointReachEnv, n_envs=2, vec_env_cls=SubprocVecEnv, wrapper_class=TimeLimit, wrapper_kwargs=dict(max_episode_steps=20)
    )
    try:
        model = ContrastiveRL("MultiInputPolicy", env, **FAST).learn(300)
        assert model._n_updates > 0
    finally:
        env.close()


def test_learn_with_vec_normalize():
    env = VecNormalize(DummyVecEnv([make_point_env]), norm_reward=False)
    model = ContrastiveRL("MultiInputPolicy", env, **FAST).learn(500)
    # The buffer keeps the original observations; samples come out normalised with the env's statistics. SB3 takes
    # an episode's last observation back from VecNormalize's normalised one (unnormalize_obs), to float32 rounding.
    assert np.abs(model.replay_buffer.observations["observation"]).max() <= 1.0 + 1e-5
    raw = model.replay_buffer.sample(2_000).observations["observation"].numpy()
    normalised = model.replay_buffer.sample(2_000, env=env).observations["observation"].numpy()
    assert abs(raw.std() - normalised.std()) > 0.2 and abs(normalised.mean()) < 0.2


def test_callbacks_progress_bar_and_loggers(tmp_path):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST)
    model.set_logger(configure(str(tmp_path / "log"), ["csv", "tensorboard"]))
    eval_callback = EvalCallback(make_point_env(), eval_freq=200, n_eval_episodes=3, log_path=str(tmp_path / "eval"))
    checkpoint = CheckpointCallback(save_freq=200, save_path=str(tmp_path / "ckpt"), name_prefix="crl")
    model.learn(450, callback=[eval_callback, checkpoint], progress_bar=True, log_interval=1)
    assert (tmp_path / "eval" / "evaluations.npz").exists()
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir()) == ["crl_200_steps.zip", "crl_400_steps.zip"]
    assert list((tmp_path / "log").glob("events.out.tfevents.*"))
    logged = pd.read_csv(tmp_path / "log" / "progress.csv")
    for name in [
        "train/critic_loss",
        "train/actor_loss",
        "train/binary_accuracy",
        "train/categorical_accuracy",
        "train/logits_pos",
        "train/logits_neg",
        "train/entropy",
        "rollout/success_rate",
        "eval/success_rate",
    ]:
        assert name in logged.columns, name
    assert logged["train/critic_loss"].notna().any()


def test_same_seed_same_result():
    def run() -> list[th.Tensor]:
        model = ContrastiveRL("MultiInputPolicy", make_point_env(), seed=3, **FAST).learn(400)
        return [p.detach().clone() for p in model.policy.parameters()]

    first, second = run(), run()
    for a, b in zip(first, second, strict=True):
        assert th.equal(a, b)
    different = ContrastiveRL("MultiInputPolicy", make_point_env(), seed=4, **FAST).learn(400)
    assert not th.equal(first[0], next(different.policy.parameters()))


class RecordMode(BaseCallback):
    def _on_step(self) -> bool:
        self.modes.append((self.model.actor.training, self.model.critic.training))
        return True

    def _on_training_start(self) -> None:
        self.modes: list[tuple[bool, bool]] = []


def test_train_and_eval_mode():
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST)
    model.policy.set_training_mode(True)
    assert model.actor.training and model.critic.training
    model.policy.set_training_mode(False)
    assert not (model.actor.training or model.critic.training)
    callback = RecordMode()
    model.learn(300, callback=callback)
    assert set(callback.modes) == {(False, False)}, "the env is stepped in eval mode"
    assert model._n_updates > 0 and model.actor.training and model.critic.training, "train() switches to train mode"


def test_deterministic_action_is_tanh_of_mean():
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST)
    obs, _ = make_point_env().reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    tensor_obs, _ = model.policy.obs_to_tensor(obs)
    mean, _, _ = model.actor.get_action_dist_params(model.policy.actor_input(tensor_obs, tensor_obs["desired_goal"]))
    np.testing.assert_allclose(action, th.tanh(mean)[0].detach().numpy(), rtol=1e-5)
    stochastic = {tuple(model.predict(obs)[0]) for _ in range(5)}
    assert len(stochastic) == 5


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(loss="cpc"),
        dict(loss="cpc_symmetric", logsumexp_coef=0.1),
        dict(loss="c_learning", policy_kwargs=dict(n_critics=1)),
    ],
)
def test_options_train(kwargs):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, **kwargs}).learn(300)
    assert model._n_updates > 0 and np.isfinite(model.logger.name_to_value["train/critic_loss"])


def test_learned_entropy_coefficient_moves():
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST, ent_coef="auto").learn(300)
    assert model.log_ent_coef is not None and model.log_ent_coef.item() != 0.0


def actor_after_one_update(bc_coef: float, scramble_critic: bool) -> list[th.Tensor]:
    """The actor after one gradient step from the same start, with or without a randomised critic."""
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, "learning_starts": 1_000}, bc_coef=bc_coef, seed=0)
    model.learn(200)  # collection only
    if scramble_critic:
        with th.no_grad():
            for parameter in model.critic.parameters():
                parameter.normal_()
    np.random.seed(0)
    th.manual_seed(0)
    model.train(gradient_steps=1, batch_size=32)
    return [parameter.detach().clone() for parameter in model.actor.parameters()]


def test_an_actor_with_behaviour_cloning_below_one_still_follows_the_critic():
    """Below bc_coef = 1 the actor's update depends on the critic (cloning alone is GCBC, which has none)."""
    for bc_coef in (0.0, 0.5):
        same = actor_after_one_update(bc_coef, False), actor_after_one_update(bc_coef, True)
        assert not all(th.equal(a, b) for a, b in zip(*same, strict=True)), bc_coef


@pytest.mark.parametrize("fraction", [0.0, 0.5, 1.0])
def test_random_goal_fraction_sets_the_share_of_random_actor_goals(fraction):
    model = ContrastiveRL(
        "MultiInputPolicy", make_point_env(), **FAST, random_goal_fraction=fraction, double_actor_batch=False, seed=0
    )
    n = 4_000
    rows, goal_index, weights = model._actor_batch(n, th.device("cpu"))
    # Row i's random goal is row i - 1's; its own is row i's.
    share = (goal_index == (rows - 1) % n).float().mean().item()
    assert abs(share - fraction) < 0.03 and th.equal(rows, th.arange(n)) and th.equal(weights, th.ones(n))
    assert ((goal_index == rows) | (goal_index == (rows - 1) % n)).all()


def test_dict_net_arch_and_one_critic_shape_the_networks():
    policy_kwargs = dict(net_arch=dict(pi=[16], qf=[32, 32]), n_critics=1, repr_dim=4)
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, "policy_kwargs": policy_kwargs}).learn(300)
    widths = lambda module: [layer.out_features for layer in module.modules() if isinstance(layer, th.nn.Linear)]  # noqa: E731
    assert widths(model.actor.latent_pi) == [16]
    assert len(model.critic.phi_heads) == len(model.critic.psi_heads) == 1
    assert widths(model.critic.phi_heads[0]) == widths(model.critic.psi_heads[0]) == [32, 32, 4]
    batch = model.replay_buffer.sample(8)
    states = model.policy.state(batch.observations)
    logits = model.critic.logits(model.critic.phi(states, batch.actions), model.critic.psi({"desired_goal": batch.goals}))
    assert logits.shape == (1, 8, 8) and model._n_updates > 0


def test_td_objectives_keep_a_polyak_target_critic():
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), loss="nce+c_learning", tau=0.5, **FAST)
    assert model.critic.n_critics == 2 and model.critic_target is not None
    before = [p.clone() for p in model.critic_target.parameters()]
    model.learn(300)
    assert "train/c_learning_weight" in model.logger.name_to_value
    for target, online, old in zip(model.critic_target.parameters(), model.critic.parameters(), before, strict=True):
        assert not target.requires_grad or target.grad is None
        assert not th.equal(target, old) and not th.equal(target, online)
    # The MC objectives need no target network.
    assert ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST).critic_target is None


@pytest.mark.parametrize(("epsilon", "kept"), [(0.0, 0.0), (1e9, 1.0)])
def test_filtered_relabeling_bounds(epsilon, kept):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), relabel_epsilon=epsilon, **FAST).learn(300)
    assert model.logger.name_to_value["train/relabel_kept_fraction"] == kept


def test_filtered_relabeling_keeps_exactly_the_rows_within_epsilon():
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), ent_coef=0.5, seed=0, **FAST).learn(300)
    data = model.replay_buffer.sample(256)
    states = model.policy.state(data.observations)
    with th.no_grad():
        gap = (
            model.actor.log_prob(model.policy.actor_input(states, data.goals), data.actions)
            - model.actor.log_prob(model.policy.actor_input(states, data.observations["desired_goal"]), data.actions)
        ).abs()
    model.relabel_epsilon = float(gap.median())  # rows on both sides of epsilon
    kept = model._filter_relabelled(data, model.relabel_epsilon)
    assert 0 < len(kept.actions) < 256
    assert th.equal(kept.goals, data.goals[gap <= model.relabel_epsilon])
    assert th.equal(kept.observations["observation"], data.observations["observation"][gap <= model.relabel_epsilon])
