"""
Train ContrastiveRL on FetchReach-v4 with the shipped hyperparameters, evaluate, save, plot.

    python -m benchmarks.fetch_reach [--seed 0] [--steps N] [--out benchmarks/results/fetch_reach/seed_0]

Writes ``crl_fetchreach.zip``, ``curve.png`` (deterministic success over training) and ``summary.json``
into ``--out`` and prints the final success rate over 50 deterministic episodes.
"""

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import gymnasium_robotics
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from stable_baselines3.common.monitor import Monitor

from benchmarks.hyperparams import load_hyperparams
from sb3_contrastive import ContrastiveRL
from sb3_contrastive.common.evaluation import GoalEvalCallback, evaluate_success

gym.register_envs(gymnasium_robotics)
ENV_ID = "FetchReach-v4"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=None, help="env steps (default: the yaml's n_timesteps)")
    parser.add_argument("--eval-freq", type=int, default=2_500)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--out", type=Path, default=None, help="default: benchmarks/results/fetch_reach/seed_<seed>")
    args = parser.parse_args()

    n_timesteps, hyperparams = load_hyperparams(ENV_ID)
    steps = args.steps or n_timesteps
    args.out = args.out or Path(f"benchmarks/results/fetch_reach/seed_{args.seed}")
    args.out.mkdir(parents=True, exist_ok=True)
    model = ContrastiveRL("MultiInputPolicy", Monitor(gym.make(ENV_ID)), seed=args.seed, verbose=0, **hyperparams)
    eval_env = Monitor(gym.make(ENV_ID))
    eval_env.reset(seed=args.seed + 1000)
    callback = GoalEvalCallback(eval_env, eval_freq=args.eval_freq, n_eval_episodes=args.eval_episodes, log_path=str(args.out))

    start = time.perf_counter()
    model.learn(steps, callback=callback, progress_bar=True)
    train_seconds = time.perf_counter() - start
    model.save(args.out / "crl_fetchreach")

    final = evaluate_success(ContrastiveRL.load(args.out / "crl_fetchreach"), eval_env, n_eval_episodes=args.eval_episodes)
    summary = {
        "env": ENV_ID,
        "seed": args.seed,
        "steps": steps,
        "train_seconds": round(train_seconds, 1),
        "env_steps_per_second": round(steps / train_seconds, 1),
        "curve_timesteps": callback.evaluations_timesteps,
        "curve_success_any": callback.success_any_history,
        "curve_success_final": [float(np.mean(s)) for s in callback.evaluations_successes],
        **final,
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))

    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(summary["curve_timesteps"], summary["curve_success_any"], marker="o", label="any step")
    ax.plot(summary["curve_timesteps"], summary["curve_success_final"], marker="s", label="final step")
    ax.set(xlabel="env steps", ylabel="success rate", ylim=(-0.02, 1.02), title=f"ContrastiveRL on {ENV_ID} (seed {args.seed})")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out / "curve.png", dpi=120)

    print(
        f"{ENV_ID}: success {final['success_final']:.2f} (final step), {final['success_any']:.2f} (any step) over "
        f"{args.eval_episodes} deterministic episodes after {steps} steps in {train_seconds:.0f} s; "
        f"model saved to {args.out / 'crl_fetchreach.zip'}"
    )


if __name__ == "__main__":
    main()
