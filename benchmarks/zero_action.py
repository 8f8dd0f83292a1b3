"""
The success of a policy that never moves, on the very evaluation episodes ``train_eval`` runs: the floor that a
learning curve must rise above (on FetchPush the block starts near its goal in 4-14 % of the episodes).

    python -m benchmarks.zero_action --env FetchPush-v4 --evaluations 20 --eval-episodes 50 --seed 0 \
        > benchmarks/results/fetch_push/zero_action_FetchPush-v4_seed_0.json

The suite's report draws ``<suite folder>/zero_action_<env id, / as _>_seed_<seed>.json`` (mean over the seeds
that have one) and subtracts each seed's floor from that seed's curve. ``--suite`` writes those files for every
task and seed that a suite has runs of, as long as its longest run's curve; a floor already there is extended
(after checking that the evaluations it holds come out the same):

    python -m benchmarks.zero_action --suite hard_tasks [--tasks ID ...] [--results DIR] [--workers 2]

``train_eval`` evaluates on one env seeded ``seed + 1000`` and never reseeds it; each evaluation starts with a
reset (``evaluate_policy``), then plays ``eval_episodes`` episodes. A policy whose actions are all 0 is run the
same way, so it sees the same episodes. Prints a JSON list: any-step success of each evaluation.
"""

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import gymnasium as gym
import gymnasium_robotics
import numpy as np
from stable_baselines3.common.env_util import make_vec_env

import sb3_contrastive
from benchmarks.suite import RESULTS, suite_jobs
from benchmarks.suite_report import floor_file
from benchmarks.suites import SUITES, Suite

gym.register_envs(gymnasium_robotics)
gym.register_envs(sb3_contrastive)  # the package's own ids too


def zero_action_success(env_id: str, evaluations: int, eval_episodes: int, seed: int = 0) -> list[float]:
    """
    :return: Any-step success of the all-zero policy at each of ``evaluations`` evaluations of ``eval_episodes``
    """
    env = make_vec_env(env_id, 1, seed + 1000)
    action = np.zeros((1, *env.action_space.shape), dtype=np.float32)
    rates = []
    for _ in range(evaluations):
        env.reset()
        successes = []
        for _ in range(eval_episodes):
            reached, done = False, False
            while not done:
                _, _, dones, infos = env.step(action)
                reached, done = reached or bool(infos[0].get("is_success")), bool(dones[0])
            successes.append(reached)
        rates.append(float(np.mean(successes)))
    return rates


def _write_floor(path: Path, env_id: str, evaluations: int, eval_episodes: int, seed: int) -> Path:
    """Write (or extend) one seed's floor to ``evaluations`` evaluations; return its file."""
    floor = zero_action_success(env_id, evaluations, eval_episodes, seed)
    if path.exists():
        kept = json.loads(path.read_text())
        if floor[: len(kept)] != kept:
            raise ValueError(
                f"{path} holds other evaluations than {env_id} seed {seed} gives now ({kept[:5]} ... against "
                f"{floor[:5]} ...): the env or its seeding changed, so delete the file to write it anew."
            )
    path.write_text(json.dumps(floor))
    return path


def suite_floors(suite: Suite, results: Path, workers: int = 1, tasks: list[str] | None = None) -> list[Path]:
    """
    Write each (task, seed) floor of a suite's runs, as long as the longest run's curve.

    :param suite: The suite
    :param results: Its results folder (where its report looks for the floors)
    :param workers: Floors computed at once, one process each
    :param tasks: These of the suite's env ids only (default: all)
    :return: The files written (floors long enough already are left as they are)
    """
    needed: dict[tuple[str, int], int] = {}
    for job in suite_jobs(suite, results):
        summary = job.out / "summary.json"
        if summary.exists() and (tasks is None or job.env_id in tasks):
            evaluations = len(json.loads(summary.read_text())["curve_success_any"])
            key = (job.env_id, job.seed)
            needed[key] = max(needed.get(key, 0), evaluations)
    work = []
    for (env_id, seed), evaluations in needed.items():
        path = floor_file(results, env_id, seed)
        if not path.exists() or len(json.loads(path.read_text())) < evaluations:
            work.append((path, env_id, evaluations, suite.tasks[env_id].eval_episodes, seed))
    with ProcessPoolExecutor(max(workers, 1)) as pool:
        return list(pool.map(_write_floor, *zip(*work, strict=True))) if work else []


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="FetchPush-v4")
    parser.add_argument("--evaluations", type=int, default=20)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--suite", choices=list(SUITES), default=None, help="write the floors of a suite's runs")
    parser.add_argument("--results", type=Path, default=None, help="with --suite: default benchmarks/results/<suite>")
    parser.add_argument("--workers", type=int, default=1, help="with --suite: floors computed at once (one core each)")
    parser.add_argument("--tasks", nargs="+", default=None, help="with --suite: these of its env ids only (default: all)")
    args = parser.parse_args()
    if args.suite is not None:
        for path in suite_floors(SUITES[args.suite], args.results or RESULTS / args.suite, args.workers, args.tasks):
            print(f"wrote {path}")
        return
    print(json.dumps(zero_action_success(args.env, args.evaluations, args.eval_episodes, args.seed)))


if __name__ == "__main__":
    main()
