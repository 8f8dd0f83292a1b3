"""
Speed and memory of ContrastiveRL against SB3's SAC + HerReplayBuffer, measured in one run.

    python -m benchmarks.speed [--steps 4000] [--compile] [--out benchmarks/results/speed.json]
    python -m benchmarks.speed --costs [--out benchmarks/results/update_costs.json]
    python -m benchmarks.speed --loops [--steps 4000] [--out benchmarks/results/loops.json]
    python -m benchmarks.speed --profile [--steps 10000] [--out benchmarks/results/profile.json]
    python -m benchmarks.speed --her-costs [--out benchmarks/results/her_update_costs.json]

Both agents use the same env (FetchReach-v4), batch (256), networks ([256, 256]) and train/gradient
frequency (16 env steps, then 16 gradient steps). Reported: env steps/s of the whole ``learn`` loop,
gradient updates/s of ``train``, ``sample()`` calls/s of the buffer, bytes per stored transition at
equal capacity, and the bare env's steps/s (the floor that physics sets). ``--compile`` adds a third
agent, ContrastiveRL with every tower and actor MLP wrapped in ``torch.compile``, and its ratios to the
plain one.

``--costs`` instead reports the arithmetic of one ContrastiveRL gradient step at batch 256 (torch's
``FlopCounterMode``), its milliseconds, and its floor: those FLOPs at this core's float32 matmul rate (bfloat16's
for ``precision="bfloat16"``). On a state task (FetchReach-v4) and on the image maze with the actor on CNNs of its
own and on the critic's, both also in bfloat16 mixed precision, and for scale SAC + HER's step on the image maze
with its benchmark entry (SB3's defaults: a CNN per image key in the actor, the critic and the target critic).

``--loops`` times the FetchPush entry's ``learn`` (its yaml settings) in each collection loop of ``LOOPS``, side by
side in one run, alternated in rounds: SB3's loop with the envs in this process (the entry's own setting), the envs in
worker processes, and the envs stepping while the gradient steps run (``step_envs_while_training``), at one and two
torch threads, with the entry's rollouts of 16 vectorised env steps or of one (each env step in flight while updates
run, the updates per env step unchanged).

``--her-costs`` reports the same for SB3's HER agents on FetchPush-v4 at the batches and widths of ``HER_UPDATES``:
rl-zoo's TQC + HER entry and the smaller ones that ``benchmarks/baselines/tqc_her_cpu.yml`` and ``sac_her.yml`` were
sized from.

``--profile`` runs the FetchPush entry's ``learn`` (its yaml settings, SB3's loop) under ``cProfile`` and splits each
env step's milliseconds into the parts of ``PROFILE_PARTS`` (physics, acting, buffer insert, sampling, the update's
forward passes and losses, backward, optimiser, logging) and the rest (SB3's loop, callbacks, Python); and the
gradient steps under torch's profiler into the share of matrix products against every other op.
"""

import argparse
import cProfile
import json
import os
import platform
import pstats
import time
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import torch as th
from sb3_contrib import TQC
from stable_baselines3 import SAC, HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from torch.utils.flop_counter import FlopCounterMode

from benchmarks.hyperparams import ENV_KEYS, load_hyperparams
from benchmarks.train_eval import make_envs, run_settings
from sb3_contrastive import ContrastiveRL

gym.register_envs(gymnasium_robotics)
ENV_ID, EPISODE_STEPS = "FetchReach-v4", 50
PRECISION_SUFFIXES = {"float32": "", "bfloat16": " (bfloat16)"}  # ContrastiveRL's precisions in --costs
COMMON = dict(
    batch_size=256, learning_starts=1_000, train_freq=16, gradient_steps=16, buffer_size=1_000_000, seed=0, device="cpu"
)


def make_agents() -> dict[str, BaseAlgorithm]:
    her = dict(
        replay_buffer_class=HerReplayBuffer, replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future")
    )
    return {
        "ContrastiveRL": ContrastiveRL(
            "MultiInputPolicy", gym.make(ENV_ID), policy_kwargs=dict(net_arch=[256, 256]), **COMMON
        ),
        "SAC+HER": SAC("MultiInputPolicy", gym.make(ENV_ID), policy_kwargs=dict(net_arch=[256, 256]), **her, **COMMON),
    }


def compile_networks(model: ContrastiveRL) -> ContrastiveRL:
    """:return: ``model`` with its phi / psi heads and actor MLPs wrapped in ``torch.compile`` (inductor)"""
    for heads in (model.policy.critic.phi_heads, model.policy.critic.psi_heads):
        for index, head in enumerate(heads):
            heads[index] = th.compile(head)
    actor = model.policy.actor
    actor.latent_pi, actor.mu, actor.log_std = (th.compile(module) for module in (actor.latent_pi, actor.mu, actor.log_std))
    return model


def timed(function: Any, repeats: int) -> float:
    """:return: calls per second"""
    start = time.perf_counter()
    for _ in range(repeats):
        function()
    return repeats / (time.perf_counter() - start)


def buffer_nbytes(buffer: Any) -> int:
    total = 0
    for value in vars(buffer).values():
        arrays = value.values() if isinstance(value, dict) else [value]
        total += sum(array.nbytes for array in arrays if isinstance(array, np.ndarray))
    return total


def steps_per_second(env_id: str, n_steps: int) -> float:
    """:return: random-action env steps per second, resets included"""
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    start = time.perf_counter()
    for _ in range(n_steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def matmul_flops_per_second(size: int = 1024, repeats: int = 20, dtype: th.dtype = th.float32) -> float:
    """:return: FLOP/s of ``size x size`` matmuls in ``dtype`` on this process's torch threads"""
    a, b = th.randn(size, size, dtype=dtype), th.randn(size, size, dtype=dtype)
    a @ b  # warm-up
    return 2 * size**3 / (1 / timed(lambda: a @ b, repeats))


def gradient_step_cost(
    model: OffPolicyAlgorithm, flops_per_second: float, batch_size: int = 256, repeats: int = 5
) -> dict[str, float]:
    """
    :param model: A model whose buffer holds finished episodes
    :param flops_per_second: The floor's arithmetic rate (``matmul_flops_per_second``)
    :return: GFLOP of one gradient step, its milliseconds (mean of ``repeats``) and its floor in milliseconds
    """
    with FlopCounterMode(display=False) as counter:
        model.train(gradient_steps=1, batch_size=batch_size)
    flops = counter.get_total_flops()
    ms = 1000 / timed(lambda: model.train(gradient_steps=1, batch_size=batch_size), repeats)
    return {"gflop": flops / 1e9, "ms": ms, "floor_ms": 1000 * flops / flops_per_second}


def update_costs() -> dict[str, dict[str, float]]:
    """:return: ``gradient_step_cost`` of the package defaults on a state task and on the image maze, and of SAC + HER"""
    settings = dict(learning_starts=10**9, buffer_size=20_000, seed=0, device="cpu")  # random actions fill the buffer
    _, sac_her_image = load_hyperparams("sb3_contrastive/PointSpiral11x11Image-v0", "sac_her")
    sac_her_image = {key: value for key, value in sac_her_image.items() if key not in (*ENV_KEYS, *settings)}
    models = {
        **{
            "FetchReach-v4 (state)" + suffix: ContrastiveRL(
                "MultiInputPolicy", gym.make(ENV_ID), precision=precision, **settings
            )
            for precision, suffix in PRECISION_SUFFIXES.items()
        },
        **{
            f"PointSpiral11x11Image-v0 (actor_encoder={encoder!r})" + suffix: ContrastiveRL(
                "MultiInputPolicy",
                gym.make("sb3_contrastive/PointSpiral11x11Image-v0"),
                policy_kwargs=dict(actor_encoder=encoder),
                precision=precision,
                **settings,
            )
            for encoder in ("own", "critic")
            for precision, suffix in PRECISION_SUFFIXES.items()
        },
        "PointSpiral11x11Image-v0 (SAC + HER)": SAC(
            "MultiInputPolicy", gym.make("sb3_contrastive/PointSpiral11x11Image-v0"), **sac_her_image, **settings
        ),
    }
    for model in models.values():
        model.learn(1_000)
        model.train(gradient_steps=2, batch_size=256)  # warm-up
    # Once per dtype, so that every floor of a precision is on the same scale.
    rates = {precision: matmul_flops_per_second(dtype=getattr(th, precision)) for precision in PRECISION_SUFFIXES}
    return {name: gradient_step_cost(model, rates[getattr(model, "precision", "float32")]) for name, model in models.items()}


# Name -> (algorithm, batch size, hidden layers) of a HER agent's update, 2 critics each.
HER_UPDATES: dict[str, tuple[type[OffPolicyAlgorithm], int, list[int]]] = {
    "TQC + HER, batch 2048 x [512, 512, 512] (rl-zoo)": (TQC, 2048, [512, 512, 512]),
    "TQC + HER, batch 512 x [256, 256, 256]": (TQC, 512, [256, 256, 256]),
    "TQC + HER, batch 256 x [256, 256, 256]": (TQC, 256, [256, 256, 256]),
    "TQC + HER, batch 256 x [256, 256]": (TQC, 256, [256, 256]),
    "SAC + HER, batch 1024 x [256, 256]": (SAC, 1024, [256, 256]),
    "SAC + HER, batch 2048 x [256, 256]": (SAC, 2048, [256, 256]),
}


def her_update_costs(
    updates: dict[str, tuple[type[OffPolicyAlgorithm], int, list[int]]] = HER_UPDATES, env_id: str = "FetchPush-v4"
) -> dict[str, dict[str, float]]:
    """:return: ``gradient_step_cost`` of each HER agent's update in ``updates``, its buffer filled by random actions"""
    rate, costs = matmul_flops_per_second(), {}
    for name, (algorithm, batch_size, net_arch) in updates.items():
        model = algorithm(
            "MultiInputPolicy",
            gym.make(env_id),
            replay_buffer_class=HerReplayBuffer,
            replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
            policy_kwargs=dict(net_arch=net_arch, n_critics=2),
            batch_size=batch_size,
            learning_starts=10**9,
            buffer_size=20_000,
            seed=0,
            device="cpu",
        )
        model.learn(1_000)
        model.train(gradient_steps=2, batch_size=batch_size)  # warm-up
        costs[name] = gradient_step_cost(model, rate, batch_size=batch_size, repeats=3)
    return costs


class Loop(NamedTuple):
    """
    :param vec_env_class: ``"dummy"`` (the envs in the learner's process) or ``"subproc"`` (in worker processes)
    :param overlap: ``step_envs_while_training``
    :param threads: Torch threads of the learner
    :param rollout_steps: Vectorised env steps per rollout, the updates per rollout scaled with them so that the
        updates per env step stay the entry's (None: the entry's ``train_freq``). With 1, every env step is in flight
        while the updates run, where the entry's 16 overlap one of 16.
    """

    vec_env_class: str
    overlap: bool
    threads: int
    rollout_steps: int | None = None


LOOPS: dict[str, Loop] = {
    "SB3 loop, envs in this process": Loop("dummy", False, 1),
    "SB3 loop, envs in workers": Loop("subproc", False, 1),
    "envs step while training, 1 thread": Loop("subproc", True, 1),
    "envs step while training, 2 threads": Loop("subproc", True, 2),
    "envs step while training, 1 env step a rollout, 1 thread": Loop("subproc", True, 1, 1),
    "envs step while training, 1 env step a rollout, 2 threads": Loop("subproc", True, 2, 1),
}


def loop_settings(hyperparams: dict[str, Any], loop: Loop) -> dict[str, Any]:
    """:return: An entry's hyperparameters in a loop: its overlap, and its rollout length at the same updates per env step"""
    settings = {**hyperparams, "step_envs_while_training": loop.overlap}
    if loop.rollout_steps is not None:
        train_freq, gradient_steps = hyperparams.get("train_freq", 1), hyperparams.get("gradient_steps", 1)
        if (gradient_steps * loop.rollout_steps) % train_freq:
            raise ValueError(
                f"{loop.rollout_steps} env steps a rollout cannot keep {gradient_steps} updates per {train_freq} steps."
            )
        settings.update(train_freq=loop.rollout_steps, gradient_steps=gradient_steps * loop.rollout_steps // train_freq)
    return settings


def collection_loops(
    env_id: str = "FetchPush-v4", steps: int = 4_000, rounds: int = 2, warm_up: int = 1_000, overrides: dict | None = None
) -> dict[str, dict[str, float]]:
    """
    :param env_id: An env with a ContrastiveRL yaml entry
    :param steps: Timed env steps of each loop, after its warm-up (``learning_starts`` and ``warm_up`` more)
    :param rounds: Rounds the timed steps are split into, the loops alternating, so that a slower phase of the
        machine hits them alike
    :param warm_up: Env steps of training before the timed ones
    :param overrides: Hyperparameters replacing the entry's (``train_eval.run_settings``)
    :return: Each loop's env steps per second of ``learn``, and its ratio to the first loop's
    """
    _, hyperparams, env_settings = run_settings(env_id, overrides=overrides)
    models = {}
    for name, loop in LOOPS.items():
        env_kwargs = {"normalize": False, **env_settings, "vec_env_class": loop.vec_env_class}
        env, _ = make_envs(env_id, gamma=hyperparams.get("gamma", 0.99), seed=0, **env_kwargs)
        settings = {**loop_settings(hyperparams, loop), "buffer_size": 200_000}
        models[name] = ContrastiveRL("MultiInputPolicy", env, seed=0, device="cpu", **settings)
    threads = th.get_num_threads()
    seconds = dict.fromkeys(models, 0.0)
    for name, model in models.items():
        th.set_num_threads(LOOPS[name].threads)
        model.learn(model.learning_starts + warm_up)
    for _ in range(rounds):
        for name, model in models.items():
            th.set_num_threads(LOOPS[name].threads)
            start = time.perf_counter()
            model.learn(steps // rounds, reset_num_timesteps=False)
            seconds[name] += time.perf_counter() - start
    th.set_num_threads(threads)
    first = next(iter(models))
    rates = {name: rounds * (steps // rounds) / seconds[name] for name in models}
    for model in models.values():
        assert model.env is not None
        model.env.close()
    return {name: {"env_steps_per_s": rate, "ratio": rate / rates[first]} for name, rate in rates.items()}


# Part of an env step -> the functions (file path suffix, name) whose cumulative time it is.
PROFILE_PARTS: dict[str, tuple[tuple[str, str], ...]] = {
    "physics (the envs' step)": (("vec_env/dummy_vec_env.py", "step_wait"),),
    "acting (policy forward)": (("common/off_policy_algorithm.py", "_sample_action"),),
    "buffer insert": (("common/off_policy_algorithm.py", "_store_transition"),),
    "sampling": (("common/buffers.py", "sample"),),
    "backward": (("torch/_tensor.py", "backward"),),
    "optimiser": (("torch/optim/optimizer.py", "wrapper"), ("torch/optim/optimizer.py", "zero_grad")),
    "logging": (("crl/crl.py", "_record"),),
}
TRAIN = ("crl/crl.py", "train")
MATMULS = ("aten::mm", "aten::addmm", "aten::bmm", "aten::matmul")


def _cumulative_seconds(stats: pstats.Stats, functions: tuple[tuple[str, str], ...]) -> float:
    """:return: The cumulative seconds of the functions (path suffix, name) in ``stats``"""
    return sum(
        row[3]
        for (path, _, name), row in stats.stats.items()  # type: ignore[attr-defined]
        if any(path.endswith(suffix) and name == function for suffix, function in functions)
    )


def profile_entry(
    env_id: str = "FetchPush-v4", steps: int = 10_000, warm_up: int = 1_000, overrides: dict | None = None
) -> dict[str, dict[str, float]]:
    """
    :param env_id: An env with a ContrastiveRL yaml entry
    :param steps: Profiled env steps of ``learn``, after ``learning_starts`` and ``warm_up`` more
    :param warm_up: Env steps of training before the profiled ones
    :param overrides: Hyperparameters replacing the entry's (``train_eval.run_settings``)
    :return: Each part's milliseconds per env step and share of the profiled time (``cProfile``'s own overhead
        included: read the shares), and the matrix products' share of the gradient steps' op time (torch's profiler)
    """
    _, hyperparams, env_settings = run_settings(env_id, overrides=overrides)
    env, _ = make_envs(env_id, gamma=hyperparams.get("gamma", 0.99), seed=0, **{"normalize": False, **env_settings})
    model = ContrastiveRL("MultiInputPolicy", env, seed=0, device="cpu", **{**hyperparams, "buffer_size": 200_000})
    model.learn(model.learning_starts + warm_up)
    profiler = cProfile.Profile()
    start = time.perf_counter()
    profiler.runcall(model.learn, steps, reset_num_timesteps=False)
    total = time.perf_counter() - start
    stats = pstats.Stats(profiler)
    seconds = {part: _cumulative_seconds(stats, functions) for part, functions in PROFILE_PARTS.items()}
    inside_train = ("sampling", "backward", "optimiser", "logging")
    seconds["forward passes and losses"] = _cumulative_seconds(stats, (TRAIN,)) - sum(seconds[p] for p in inside_train)
    seconds["the rest (SB3's loop, callbacks, Python)"] = total - sum(seconds.values())
    parts = {part: {"ms_per_env_step": 1000 * s / steps, "share": s / total} for part, s in seconds.items()}
    with th.profiler.profile(activities=[th.profiler.ProfilerActivity.CPU]) as torch_profile:
        model.train(gradient_steps=32, batch_size=model.batch_size)
    op_times = {event.key: event.self_cpu_time_total for event in torch_profile.key_averages()}
    matmul_share = sum(t for key, t in op_times.items() if key in MATMULS) / sum(op_times.values())
    env.close()
    return {**parts, "total": {"ms_per_env_step": 1000 * total / steps, "matmul_share_of_update_ops": matmul_share}}


def write_results(results: dict[str, dict[str, Any]], out: Path, digits: int = 2) -> None:
    """Write ``results`` to the JSON file ``out`` and print them, a row per line, floats rounded to ``digits``."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    for name, row in results.items():
        print(name, {key: round(value, digits) if isinstance(value, float) else value for key, value in row.items()})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=4_000, help="timed env steps of the learn loop, after warm-up")
    parser.add_argument("--compile", action="store_true", help="also time ContrastiveRL with torch.compile")
    parser.add_argument("--costs", action="store_true", help="only FLOPs and ms of one gradient step, against their floor")
    parser.add_argument("--loops", action="store_true", help="only the FetchPush entry's learn in each collection loop")
    parser.add_argument("--profile", action="store_true", help="only the FetchPush entry's env step, part by part")
    parser.add_argument("--her-costs", action="store_true", help="only FLOPs and ms of SB3's HER agents' updates")
    parser.add_argument("--out", type=Path, default=None, help="default: benchmarks/results/speed.json (update_costs.json)")
    args = parser.parse_args()
    if args.her_costs:
        costs = {**her_update_costs(), "machine": {"platform": platform.platform(), "threads": th.get_num_threads()}}
        write_results(costs, args.out or Path("benchmarks/results/her_update_costs.json"))
        return
    if args.profile:
        profile = {**profile_entry(steps=args.steps), "machine": {"platform": platform.platform(), "cpus": os.cpu_count()}}
        write_results(profile, args.out or Path("benchmarks/results/profile.json"), digits=3)
        return
    if args.loops:
        loops = {**collection_loops(steps=args.steps), "machine": {"platform": platform.platform(), "cpus": os.cpu_count()}}
        write_results(loops, args.out or Path("benchmarks/results/loops.json"))
        return
    if args.costs:
        costs = {**update_costs(), "machine": {"platform": platform.platform(), "threads": th.get_num_threads()}}
        write_results(costs, args.out or Path("benchmarks/results/update_costs.json"))
        return

    agents = make_agents()
    if args.compile:
        agents["ContrastiveRL (torch.compile)"] = compile_networks(make_agents()["ContrastiveRL"])
    for model in agents.values():
        model.learn(COMMON["learning_starts"] + 2 * EPISODE_STEPS)  # fill past learning_starts; warms up torch
    # Alternate the agents in short rounds, so that a slower phase of a shared machine hits both alike.
    rounds = 4
    seconds = dict.fromkeys(agents, 0.0)
    updates_per_s: dict[str, list[float]] = {name: [] for name in agents}
    for _ in range(rounds):
        for name, model in agents.items():
            start = time.perf_counter()
            model.learn(args.steps // rounds, reset_num_timesteps=False)
            seconds[name] += time.perf_counter() - start
            updates_per_s[name].append(16 * timed(lambda model=model: model.train(gradient_steps=16, batch_size=256), 8))

    results: dict[str, dict[str, float]] = {}
    for name, model in agents.items():
        buffer = model.replay_buffer
        transitions = buffer.buffer_size * buffer.n_envs
        if isinstance(buffer, HerReplayBuffer):
            bytes_per_transition = buffer_nbytes(buffer) / transitions
        else:  # T + 1 rows hold an episode of T transitions
            bytes_per_transition = buffer_nbytes(buffer) / (transitions * EPISODE_STEPS / (EPISODE_STEPS + 1))
        results[name] = {
            "learn_env_steps_per_s": rounds * (args.steps // rounds) / seconds[name],
            "gradient_updates_per_s": float(np.median(updates_per_s[name])),
            "buffer_samples_per_s": timed(lambda buffer=buffer: buffer.sample(256), 500),
            "bytes_per_transition": bytes_per_transition,
        }
    results["ratios (ContrastiveRL / SAC+HER)"] = {
        key: results["ContrastiveRL"][key] / results["SAC+HER"][key] for key in results["ContrastiveRL"]
    }
    if args.compile:
        compiled = results["ContrastiveRL (torch.compile)"]
        results["ratios (torch.compile / plain ContrastiveRL)"] = {
            key: compiled[key] / results["ContrastiveRL"][key] for key in ("learn_env_steps_per_s", "gradient_updates_per_s")
        }
    results["bare env"] = {"env_steps_per_s": steps_per_second(ENV_ID, 5_000)}
    results["machine"] = {"platform": platform.platform(), "cpus": th.get_num_threads(), "torch": th.__version__}  # type: ignore[dict-item]
    write_results(results, args.out or Path("benchmarks/results/speed.json"), digits=3)


if __name__ == "__main__":
    main()
