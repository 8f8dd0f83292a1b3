"""
Robustness to perturbed scenes (the paper's appendix F.5): a saved agent evaluated on every variant of its
image Fetch task (original, object colour, table colour, initial arm position), as a bar plot.

    MUJOCO_GL=egl python -m benchmarks.robustness --model DIR/model.zip --env sb3_contrastive/FetchPushImage-v0 \
        [--episodes 20] [--repeats 5] [--out DIR]

Train the agent first, e.g. ``python -m benchmarks.train_eval --env sb3_contrastive/FetchPushImage-v0``.
As in the paper, each variant is evaluated on ``--episodes`` episodes, ``--repeats`` times (the std is over
repeats); every variant sees the same seeds. Writes ``robustness.json`` and ``robustness.png`` next to
the model (or into ``--out``).
"""

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from sb3_contrastive import ContrastiveRL
from sb3_contrastive.common.robustness import evaluate_perturbations

# Appendix F.5: success of the paper's NCE agent on image fetch push (mean +- std over 5 x 20 trials).
PAPER_FETCH_PUSH = {
    "original": (0.78, 0.05),
    "object_color": (0.73, 0.10),
    "table_color": (0.0, 0.0),
    "arm_position": (0.87, 0.06),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--env", required=True, help="the image Fetch task the agent was trained on")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="default: the model's folder")
    args = parser.parse_args()
    out = args.out or args.model.parent
    out.mkdir(parents=True, exist_ok=True)

    model = ContrastiveRL.load(args.model, device="cpu")
    results = evaluate_perturbations(model, args.env, n_eval_episodes=args.episodes, n_repeats=args.repeats, seed=args.seed)
    (out / "robustness.json").write_text(json.dumps({"env": args.env, "model": str(args.model), "results": results}, indent=2))

    names = list(results)
    fig, ax = plt.subplots(figsize=(5.5, 3.2))
    ax.bar(names, [results[n]["success_any_mean"] for n in names], yerr=[results[n]["success_any_std"] for n in names],
           capsize=4, color="#1f77b4", label="this agent")  # fmt: skip
    if args.env == "sb3_contrastive/FetchPushImage-v0":
        paper = [PAPER_FETCH_PUSH[n] for n in names]
        ax.errorbar(
            names, [m for m, _ in paper], yerr=[s for _, s in paper], fmt="D", color="#d62728", capsize=4, label="paper (F.5)"
        )
    ax.set(ylabel="success rate (any step)", ylim=(0, 1.02), title=f"Perturbations of {args.env}")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "robustness.png", dpi=120)
    plt.close(fig)
    for name in names:
        r = results[name]
        print(f"{name:>14}: {r['success_any_mean']:.2f} ± {r['success_any_std']:.2f} (any step), "
              f"{r['success_final_mean']:.2f} ± {r['success_final_std']:.2f} (final step)")  # fmt: skip


if __name__ == "__main__":
    main()
