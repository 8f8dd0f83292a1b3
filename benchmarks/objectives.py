"""
Every critic objective on the same tasks, seeds and budgets; one process per (task, objective, seed).

    python -m benchmarks.objectives [--envs FetchReach-v4 FetchPush-v4] [--seeds 0] [--steps 20000] [--workers 2]

Each job runs ``benchmarks.train_eval`` with only ``loss`` changed from the task's shipped config
(one torch thread per job), writing ``benchmarks/results/objectives/<env>/<loss>/seed_<seed>``.
Then ``table.md`` (final success and wall time) and ``curves_<env>.png`` are written there.
"""

import argparse
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sb3_contrastive.crl.crl import CRITIC_LOSSES

RESULTS = Path("benchmarks/results/objectives")


def run_job(env_id: str, loss: str, seed: int, steps: int) -> Path:
    """Train and evaluate one (task, objective, seed) in its own process; return its output folder."""
    out = RESULTS / env_id.replace("/", "_") / loss / f"seed_{seed}"
    if not (out / "summary.json").exists():
        command = [sys.executable, "-m", "benchmarks.train_eval", "--env", env_id, "--seed", str(seed), "--steps", str(steps),
                   "--set", f"loss={loss}", "--out", str(out)]  # fmt: skip
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        subprocess.run(command, check=True, env=env, stdout=subprocess.DEVNULL)
    return out


def _mean_std(values: list[float]) -> str:
    return f"{np.mean(values):.2f} ± {np.std(values):.2f}" if len(values) > 1 else f"{values[0]:.2f}"


def write_report(env_ids: list[str], losses: list[str]) -> str:
    """Aggregate the summaries into a markdown table and one curve plot per task."""
    lines = ["| task | objective | seeds | steps | final success (final step) | final success (any step) | wall time (s) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for env_id in env_ids:
        fig, ax = plt.subplots(figsize=(6, 3.6))
        for loss in losses:
            summaries = [
                json.loads(p.read_text())
                for p in sorted((RESULTS / env_id.replace("/", "_") / loss).glob("seed_*/summary.json"))
            ]
            if not summaries:
                continue
            final, any_step = [s["success_final"] for s in summaries], [s["success_any"] for s in summaries]
            seconds = [s["train_seconds"] for s in summaries]
            lines.append(
                f"| {env_id} | {loss} | {len(summaries)} | {summaries[0]['steps']} "
                f"| {_mean_std(final)} | {_mean_std(any_step)} | {np.mean(seconds):.0f} |"
            )
            curves = np.array([s["curve_success_any"] for s in summaries])
            mean, std = curves.mean(0), curves.std(0)
            ax.plot(summaries[0]["curve_timesteps"], mean, label=loss)
            ax.fill_between(summaries[0]["curve_timesteps"], mean - std, mean + std, alpha=0.15)
        ax.set(xlabel="env steps", ylabel="success rate (any step)", ylim=(-0.02, 1.02), title=f"Objectives on {env_id}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(RESULTS / f"curves_{env_id.replace('/', '_')}.png", dpi=120)
        plt.close(fig)
    table = "\n".join(lines) + "\n"
    (RESULTS / "table.md").write_text(table)
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["FetchReach-v4", "FetchPush-v4"])
    parser.add_argument("--losses", nargs="+", default=list(CRITIC_LOSSES), choices=CRITIC_LOSSES)
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--workers", type=int, default=2, help="jobs run at once (one core each)")
    args = parser.parse_args()
    jobs = [(env_id, loss, seed) for env_id in args.envs for seed in args.seeds for loss in args.losses]
    with ThreadPoolExecutor(args.workers) as pool:
        for out in pool.map(lambda job: run_job(*job, args.steps), jobs):
            print(f"done: {out}", flush=True)
    print(write_report(args.envs, args.losses))


if __name__ == "__main__":
    main()
