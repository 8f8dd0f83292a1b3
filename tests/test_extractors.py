"""Images minus their running mean: the centering's arithmetic, where the policy puts it, what it saves and copies."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC, HerReplayBuffer
from stable_baselines3.common.logger import configure
from stable_baselines3.common.torch_layers import FlattenExtractor

from benchmarks.hyperparams import load_hyperparams
from sb3_contrastive import ContrastiveRL
from sb3_contrastive.common.extractors import CenteredCombinedExtractor, ImageCentering

IMAGE_ENV = "sb3_contrastive/PointSpiral11x11Image-v0"


def test_centering_subtracts_the_running_mean_of_training_batches_only():
    centering = ImageCentering((1, 2, 2), momentum=0.5)
    first, second = th.full((4, 1, 2, 2), 2.0), th.full((4, 1, 2, 2), 4.0)
    th.testing.assert_close(centering(first), th.zeros_like(first))  # the first batch's mean, as it is
    out = centering(second)  # mean 2 + 0.5 * (4 - 2) = 3
    th.testing.assert_close(centering.running_mean, th.full((1, 2, 2), 3.0))
    th.testing.assert_close(out, th.ones_like(second))
    centering.eval()
    th.testing.assert_close(centering(first), -th.ones_like(first))  # evaluation reads the mean, does not move it
    assert int(centering.num_batches_tracked) == 2
    # A pixel that never changes is 0 after it; one that changes keeps its change.
    centering = ImageCentering((1, 1, 2))
    images = th.tensor([[[[0.5, 0.0]]], [[[0.5, 1.0]]]])
    th.testing.assert_close(centering(images)[:, 0, 0], th.tensor([[0.0, -0.5], [0.0, 0.5]]))


def image_model(**kwargs) -> ContrastiveRL:
    return ContrastiveRL(
        "MultiInputPolicy",
        gym.make(IMAGE_ENV),
        learning_starts=100,
        buffer_size=1_000,
        batch_size=16,
        train_freq=50,
        gradient_steps=2,
        seed=0,
        device="cpu",
        **{"policy_kwargs": dict(net_arch=[32, 32], repr_dim=8, center_images=True), **kwargs},
    )


def test_center_images_centers_every_cnn_and_the_zip_keeps_the_means(tmp_path):
    policy_kwargs = dict(net_arch=[32, 32], repr_dim=8, center_images=True, actor_encoder="own")
    model = image_model(policy_kwargs=policy_kwargs).learn(300)
    extractors = [model.critic.phi_extractor, model.critic.psi_extractor, model.actor.features_extractor]
    assert all(isinstance(extractor, CenteredCombinedExtractor) for extractor in extractors)
    centerings = [m for m in model.policy.modules() if isinstance(m, ImageCentering)]
    assert len(centerings) == 4  # the critic's observation and goal CNNs, the actor's two
    assert all(int(c.num_batches_tracked) > 0 for c in centerings), "training moved every mean"
    # The mean image is the maze: a wall pixel stays dark, a floor pixel light (in [0, 1] after SB3's scaling).
    mean = model.critic.phi_extractor.extractors["observation"][0].running_mean
    walls = th.as_tensor(gym.make(IMAGE_ENV).unwrapped.walls)
    assert mean.shape == (3, 64, 64) and mean.max() <= 1.0
    assert mean[:, 0, 0].mean() < 0.3 if walls[0, 0] else mean[:, 0, 0].mean() > 0.7

    obs, _ = gym.make(IMAGE_ENV).reset(seed=1)
    action = model.predict(obs, deterministic=True)[0]
    model.save(tmp_path / "centered")
    loaded = ContrastiveRL.load(tmp_path / "centered")
    assert loaded.policy.center_images
    for saved, restored in zip(centerings, [m for m in loaded.policy.modules() if isinstance(m, ImageCentering)], strict=True):
        th.testing.assert_close(saved.running_mean, restored.running_mean)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], action, rtol=1e-5)


def test_target_critic_copies_the_running_means():
    model = image_model(loss="td_infonce").learn(300)
    online = [m for m in model.critic.modules() if isinstance(m, ImageCentering)]
    target = [m for m in model.critic_target.modules() if isinstance(m, ImageCentering)]
    assert online and len(online) == len(target)
    for o, t in zip(online, target, strict=True):
        assert o.running_mean.abs().sum() > 0
        th.testing.assert_close(o.running_mean, t.running_mean)


def test_center_images_needs_the_combined_extractor():
    with pytest.raises(ValueError, match=r"center_images subtracts the running mean image .* FlattenExtractor"):
        image_model(policy_kwargs=dict(center_images=True, features_extractor_class=FlattenExtractor))


def critic_separation(settings: dict, updates: int) -> float:
    """:return: the last batch's mean positive minus mean negative logit after ``updates`` on the image maze"""
    model = ContrastiveRL(
        "MultiInputPolicy",
        gym.make(IMAGE_ENV),
        learning_starts=10**9,  # random actions only: the buffer fills, then the critic trains on it
        buffer_size=5_000,
        seed=0,
        device="cpu",
        ent_coef="auto",
        target_entropy=0.0,
        **settings,
    ).learn(3_000)
    model.set_logger(configure(None, []))
    model.train(gradient_steps=updates, batch_size=128)
    return model.logger.name_to_value["train/logits_pos"] - model.logger.name_to_value["train/logits_neg"]


@pytest.mark.slow
def test_the_image_maze_critic_learns_with_the_entrys_settings_and_collapses_without():
    # The entry before: the paper's NCE on raw images, one logit for every pair (as it stayed for 51,600 env steps).
    assert abs(critic_separation({"policy_kwargs": dict(actor_encoder="critic")}, 150)) < 0.01
    # The entry: backward InfoNCE without the logsumexp penalty, on centered images (measured: ~2 at 100 updates).
    _, entry = load_hyperparams(IMAGE_ENV, "contrastive_rl")
    entry = {key: value for key, value in entry.items() if key in ("loss", "logsumexp_coef", "policy_kwargs")}
    assert critic_separation(entry, 150) > 1.0


def test_sb3_sac_takes_the_centered_extractor_and_its_target_copies_the_means():
    # An SB3 features extractor like any other: SAC + HER on the image maze, whose target critic copies "running_"
    # statistics (batch norm's) after each update, and so the means too.
    model = SAC(
        "MultiInputPolicy",
        gym.make(IMAGE_ENV),
        replay_buffer_class=HerReplayBuffer,
        buffer_size=300,
        learning_starts=250,
        batch_size=16,
        policy_kwargs=dict(features_extractor_class=CenteredCombinedExtractor),
        seed=0,
        device="cpu",
    ).learn(300)
    online = [m for m in model.critic.modules() if isinstance(m, ImageCentering)]
    target = [m for m in model.critic_target.modules() if isinstance(m, ImageCentering)]
    assert len(online) == len(target) == 3  # observation, achieved and desired goal
    for o, t in zip(online, target, strict=True):
        assert int(o.num_batches_tracked) > 0
        th.testing.assert_close(o.running_mean, t.running_mean)
