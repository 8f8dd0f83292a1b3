"""
The prepared GPU check: gradient updates/s of a state task and of an image task, and whole-loop env steps/s,
on one device, written to a JSON file. ``benchmarks/gpu_check.sh`` runs it on CUDA in under 5 minutes.

    python -m benchmarks.gpu_check --device cuda [--out benchmarks/results/gpu_check.json]
    python -m benchmarks.gpu_check --device cpu --seconds 2     # the same figures on this machine

Each figure is timed over ``--seconds`` after a warm-up; CUDA timings synchronise once per measurement, not
per gradient step (``train()`` itself has no host sync per step).
"""

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import gymnasium_robotics
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from benchmarks.train_eval import machine
from sb3_contrastive import ContrastiveRL

gym.register_envs(gymnasium_robotics)
# (env id, algorithm keyword arguments): a state task with the paper's networks, an image task with its CNN towers.
TASKS: dict[str, tuple[str, dict[str, Any]]] = {
    "state": ("FetchReach-v4", {}),
    "image": ("sb3_contrastive/PointSpiral11x11Image-v0", {"ent_coef": "auto", "target_entropy": 0.0}),
}


def synchronize(device: th.device) -> None:
    if device.type == "cuda":
        th.cuda.synchronize(device)


def rate(function: Any, seconds: float, device: th.device, unit: int = 1) -> float:
    """:return: ``unit`` times the calls of ``function`` per second, over at least ``seconds`` after one warm-up call"""
    function()
    synchronize(device)
    calls, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        function()
        calls += 1
    synchronize(device)
    return unit * calls / (time.perf_counter() - start)


def check(device: str, seconds: float, n_envs: int = 4, batch_size: int = 256) -> dict[str, Any]:
    """
    :param device: Torch device of the networks
    :param seconds: Timing window of each figure
    :param n_envs: Envs of the whole-loop measurement
    :param batch_size: Batch of the gradient updates
    :return: Updates/s and env steps/s of each task
    """
    results: dict[str, Any] = {"device": device, "machine": machine()}
    if device.startswith("cuda"):
        results["gpu"] = th.cuda.get_device_name(th.device(device))
    for name, (env_id, kwargs) in TASKS.items():
        env = make_vec_env(env_id, n_envs=n_envs, seed=0)
        model = ContrastiveRL(
            "MultiInputPolicy",
            env,
            batch_size=batch_size,
            learning_starts=400,
            buffer_size=20_000,
            train_freq=16,
            gradient_steps=16,
            device=device,
            seed=0,
            **kwargs,
        )
        model.learn(600)  # fills the buffer with whole episodes
        results[f"{name}_updates_per_second"] = round(
            rate(lambda m=model: m.train(16, batch_size), seconds, model.device, 16), 1
        )
        rollout = 16 * n_envs  # one collection phase and its 16 updates
        results[f"{name}_env_steps_per_second"] = round(
            rate(lambda m=model, n=rollout: m.learn(n, reset_num_timesteps=False), seconds, model.device, rollout), 1
        )
        results[f"{name}_env"] = env_id
        env.close()
        print(json.dumps(results), flush=True)
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--seconds", type=float, default=20.0, help="timing window of each figure")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/gpu_check.json"))
    args = parser.parse_args()
    if args.device.startswith("cuda") and not th.cuda.is_available():
        raise SystemExit("No CUDA device here: run this on a GPU machine, or pass --device cpu.")
    results = check(args.device, args.seconds)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    print(f"written to {args.out}")


if __name__ == "__main__":
    main()
