"""bfloat16 mixed precision: the networks in bfloat16, the logits and losses in float32, the update that of float32."""

import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import set_random_seed
from torch import nn

from sb3_contrastive import GCBC, ContrastiveRL
from sb3_contrastive.common.evaluation import evaluate_success
from sb3_contrastive.common.off_policy import GoalOffPolicyAlgorithm
from sb3_contrastive.common.precision import PRECISIONS, autocast
from sb3_contrastive.crl.losses import CRITIC_LOSSES, nce_loss

IMAGE_ENV = "sb3_contrastive/PointSpiral11x11Image-v0"


def twins(
    env_id: str, steps: int, algorithm: type[GoalOffPolicyAlgorithm] = ContrastiveRL, **settings
) -> tuple[GoalOffPolicyAlgorithm, GoalOffPolicyAlgorithm]:
    """:return: a float32 and a bfloat16 model of the same initial weights, sharing one buffer of random steps"""
    models = [
        algorithm(
            "MultiInputPolicy",
            gym.make(env_id),
            learning_starts=10**9,  # random actions only: the buffer fills, nothing trains
            batch_size=64,
            buffer_size=3_000,
            precision=precision,
            seed=0,
            device="cpu",
            **{"policy_kwargs": dict(net_arch=[64, 64], repr_dim=16), **settings},
        )
        for precision in PRECISIONS
    ]
    models[0].learn(steps)
    models[1].replay_buffer = models[0].replay_buffer
    models[1].set_logger(configure(None, []))
    for fp32, bf16 in zip(models[0].policy.state_dict().values(), models[1].policy.state_dict().values(), strict=True):
        assert th.equal(fp32, bf16)
    return models[0], models[1]


def first_layer_dtypes(model: ContrastiveRL) -> list[th.dtype]:
    """:return: the dtypes that the critic's first layer (a convolution, or a tower's linear) outputs from now on"""
    dtypes: list[th.dtype] = []

    def record(module: nn.Module, inputs: tuple[th.Tensor, ...], output: th.Tensor) -> None:
        dtypes.append(output.dtype)

    next(m for m in model.critic.modules() if isinstance(m, (nn.Conv2d, nn.Linear))).register_forward_hook(record)
    return dtypes


def critic_pass(model: ContrastiveRL, data) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """:return: the logits, NCE loss and critic gradient of a batch, as ``train`` computes them"""
    with autocast(model.device, model.precision):
        states = model.policy.state(data.observations)
        phi = model.critic.phi(states, data.actions)
        logits = model.critic.logits(phi, model.critic.psi({"desired_goal": data.goals}))
    loss = nce_loss(logits)
    gradient = th.autograd.grad(loss, list(model.critic.parameters()))
    return logits, loss, th.cat([g.flatten() for g in gradient])


@pytest.mark.parametrize(("env_id", "steps"), [(IMAGE_ENV, 500), ("sb3_contrastive/PointReach-v0", 1_000)])
def test_bfloat16_gives_the_float32_update_to_bfloat16_rounding(env_id, steps):
    fp32, bf16 = twins(env_id, steps)
    th.manual_seed(0)
    data = fp32.replay_buffer.sample(64)
    dtypes, bf16_dtypes = first_layer_dtypes(fp32), first_layer_dtypes(bf16)
    logits, loss, gradient = critic_pass(fp32, data)
    bf16_logits, bf16_loss, bf16_gradient = critic_pass(bf16, data)
    # The networks ran in bfloat16; the logits matrix came out in float32.
    assert set(dtypes) == {th.float32} and set(bf16_dtypes) == {th.bfloat16}
    assert bf16_logits.dtype == bf16_loss.dtype == th.float32
    # bfloat16 keeps 8 significant bits, a rounding of 2^-9 (0.2 %) of each operand of each layer's matmul (sums
    # accumulate in float32). Through the CNN and the towers' 3 layers this measured 0.7-1.1 % of the logits' scale
    # and 0.4-0.6 % of the gradient's norm: bounds of 3 %. A mistake (a layer in float16's range, a wrong cast)
    # errs by its whole size.
    assert (bf16_logits - logits).abs().max() <= 0.03 * logits.abs().max()
    assert (bf16_loss - loss).abs() <= 0.03 * loss.abs()
    assert (bf16_gradient - gradient).norm() <= 0.03 * gradient.norm()
    assert (bf16_gradient - gradient).norm() > 0, "the bfloat16 update rounded nothing: it ran in float32"


def test_the_actor_distribution_is_float32_under_bfloat16():
    fp32, bf16 = twins("sb3_contrastive/PointReach-v0", 1_000)
    data = fp32.replay_buffer.sample(64)
    actor_obs = {key: data.observations[key] for key in ("observation", "desired_goal")}
    mean, log_std = fp32.actor.get_action_dist_params(actor_obs)[:2]
    with autocast(bf16.device, "bfloat16"):
        bf16_mean, bf16_log_std = bf16.actor.get_action_dist_params(actor_obs)[:2]
        _, log_prob = bf16.actor.action_log_prob(actor_obs)
    assert bf16_mean.dtype == bf16_log_std.dtype == log_prob.dtype == th.float32
    # The same 8-bit rounding as the critic's, through the actor's 3 layers.
    assert (bf16_mean - mean).abs().max() <= 0.03 * mean.abs().max()
    assert (bf16_log_std - log_std).abs().max() <= 0.03 * log_std.abs().max()


def test_bfloat16_training_runs_its_forward_passes_in_bfloat16_and_saves_float32_weights(tmp_path):
    fp32, bf16 = twins(IMAGE_ENV, 500)
    convolutions = [m for m in bf16.critic.modules() if isinstance(m, nn.Conv2d)]
    assert convolutions and all(m.weight.is_contiguous(memory_format=th.channels_last) for m in convolutions)
    for model, dtype in ((fp32, th.float32), (bf16, th.bfloat16)):
        dtypes = first_layer_dtypes(model)
        before = [p.detach().clone() for p in model.critic.parameters()]
        model.train(gradient_steps=2, batch_size=16)
        assert dtypes and set(dtypes) == {dtype}
        assert any(not th.equal(b, p) for b, p in zip(before, model.critic.parameters(), strict=True)), "it trained"
        assert all(p.dtype == th.float32 for p in model.policy.parameters())
    assert np.isfinite(bf16.logger.name_to_value["train/critic_loss"])

    obs, _ = gym.make(IMAGE_ENV).reset(seed=0)
    action, _ = bf16.predict(obs, deterministic=True)
    bf16.save(tmp_path / "bf16")
    loaded = ContrastiveRL.load(tmp_path / "bf16")
    assert loaded.precision == "bfloat16"
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], action, rtol=1e-5)

    # A zip saved before the option existed holds no precision: it trains on in float32, as it was trained.
    with zipfile.ZipFile(tmp_path / "bf16.zip") as archive:
        files = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(files["data"])
    del data["precision"]
    files["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(tmp_path / "old.zip", "w") as archive:
        for name, content in files.items():
            archive.writestr(name, content)
    assert ContrastiveRL.load(tmp_path / "old").precision == "float32"


@pytest.mark.slow
def test_learns_point_reach_in_bfloat16():
    # test_learning's NCE check at bfloat16: the same env, settings, steps and bar.
    env_id = "sb3_contrastive/PointReach-v0"
    model = ContrastiveRL(
        "MultiInputPolicy",
        make_vec_env(env_id, n_envs=1, seed=0),
        learning_starts=1_000,
        batch_size=128,
        ent_coef="auto",
        precision="bfloat16",
        policy_kwargs=dict(net_arch=[64, 64], repr_dim=16),
        seed=0,
        device="cpu",
    )
    model.learn(5_000)
    env = gym.make(env_id)
    env.reset(seed=200)
    assert evaluate_success(model, env, n_eval_episodes=50)["success_any"] >= 0.7


@pytest.mark.parametrize("loss", [*CRITIC_LOSSES, "gcbc"])
def test_every_objective_takes_the_float32_step_in_bfloat16(loss):
    # The density of vector goals sizes its own output, and GCBC has no critic: neither takes repr_dim.
    settings = {"policy_kwargs": dict(net_arch=[64, 64])} if loss in ("gcbc", "model_based") else {}
    settings = {**settings, **({"algorithm": GCBC} if loss == "gcbc" else {"loss": loss})}
    models = []
    for model in twins("sb3_contrastive/PointReach-v0", 600, **settings):
        set_random_seed(1)  # the same batch for both (the buffer draws with numpy, the actor with torch)
        model.train(gradient_steps=1, batch_size=64)
        models.append(model.logger.name_to_value)
    key = "train/actor_loss" if loss == "gcbc" else "train/critic_loss"
    # The first step's losses, from the same weights and batch: bfloat16's rounding (see above) apart.
    assert models[1][key] == pytest.approx(models[0][key], rel=0.03, abs=1e-3)
    assert models[1][key] != models[0][key], "bfloat16 rounded nothing: the step ran in float32"
