"""
Representation transfer (the paper's appendix F.4): ContrastiveRL on ``--env`` from scratch, and with its
phi and psi towers initialised from a saved agent (``--source``, trained on another task with the same
observation spaces and networks); same seed, steps and hyperparameters. Plots both success curves.

    python -m benchmarks.transfer --source SOURCE/model.zip --env sb3_contrastive/PointSpiral11x11-v0 \
        [--steps 15000] [--seed 0] [--set learning_starts=1000] [--out benchmarks/results/transfer]

Writes ``scratch/`` and ``transfer/`` run folders (as ``benchmarks.train_eval``) and ``transfer.png``.
"""

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from benchmarks.train_eval import parse_overrides, train_eval


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--source", type=Path, required=True, help="zip of the ContrastiveRL agent to transfer from")
    parser.add_argument("--env", required=True, help="the new task")
    parser.add_argument("--steps", type=int, default=15_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="hyperparameter overrides")
    parser.add_argument("--eval-freq", type=int, default=2_500)
    parser.add_argument("--eval-episodes", type=int, default=30)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/transfer"))
    args = parser.parse_args()

    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    for name, init_from in (("scratch", None), ("transfer", args.source)):
        out = args.out / name
        if (out / "summary.json").exists():
            summary = json.loads((out / "summary.json").read_text())
        else:
            overrides = parse_overrides(args.set)
            summary = train_eval(
                args.env, args.seed, out, args.steps, overrides, args.eval_freq, args.eval_episodes, init_from=init_from
            )
        ax.plot(
            summary["curve_timesteps"], summary["curve_success_any"], marker="o", label=f"{name}: {summary['success_any']:.2f}"
        )
        print(f"{name}: success {summary['success_any']:.2f} (any step), {summary['success_final']:.2f} (final step)")
    ax.set(
        xlabel="env steps",
        ylabel="success rate (any step)",
        ylim=(-0.02, 1.02),
        title=f"{args.env}: scratch vs transferred phi, psi",
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, title=f"source: {args.source}", title_fontsize=5)
    fig.tight_layout()
    fig.savefig(args.out / "transfer.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
