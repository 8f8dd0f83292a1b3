"""
Benchmark suites: (task, agent, seed) jobs, each an independent ``benchmarks.train_eval`` process with its
own log folder, fanned out on this machine or a cluster, then aggregated into a table and curve plots.

    python -m benchmarks.suite quick [--seeds 0 1 2] [--workers 2]            # about 30 min on 2 cores
    python -m benchmarks.suite paper --launcher submitit --slurm-partition cpu  # 1M steps, 5 seeds: a cluster
    python -m benchmarks.suite objectives                                     # every critic objective
    python -m benchmarks.suite ablations                                      # the paper code's details
    python -m benchmarks.suite fetch_push                                     # push: equal wall-clock
    python -m benchmarks.suite fetch_push_60                                  # push: 60 minutes a run
    python -m benchmarks.suite goal_dimension --workers 1                     # F.2: goal dims, model-based
    python -m benchmarks.suite ladder --tasks FetchReach-v4 --agents gcbc     # some of a suite's jobs
    python -m benchmarks.suite quick --report                                 # only aggregate what has run
    python -m benchmarks.suite image_maze --session-minutes 140 --results ~/sb3c-runs/image_maze  # over sessions

Jobs write ``benchmarks/results/<suite>/<env>/<agent>/seed_<seed>`` (SB3 CSV and tensorboard logs,
deterministic evaluations, ``summary.json``); a job whose run has ended is not run again. With
``--session-minutes M`` each job trains M minutes in this launch; a job stopped there (or killed) goes on
from its last checkpoint at the next launch of the same command (tasks with ``checkpoint_freq``).
``--launcher local`` runs ``--workers`` jobs at once (one torch thread each); ``ray`` submits them to a
Ray cluster (``--ray-address``, or a local one); ``submitit`` to Slurm (or to local processes where
there is no Slurm). Workers must see this repository at the same path (a shared file system).
The report (``benchmarks.suite_report``) is ``table.md`` (final success mean +- std over seeds, steps, wall time,
command, machine, and where ``benchmarks.zero_action`` has written a seed's floor, the success over it) and
``curves_<env>.png`` (success over training, mean +- std over seeds) in the suite's folder. The suites are defined in
``benchmarks.suites``, their agents in ``benchmarks.agents``.
"""

import argparse
import json
import os
import subprocess
import sys
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import torch as th
from torch import nn

from benchmarks.agents import AGENTS
from benchmarks.suite_report import write_report
from benchmarks.suites import SUITES, Suite, Task
from sb3_contrastive.common.checkpoints import latest_checkpoint

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


@dataclass(frozen=True)
class Job:
    """
    One (task, agent, seed) run of a suite.

    :param session_minutes: Training minutes of this launch of the job (None: until the run ends); a job stopped
        there is checkpointed and the next launch goes on from it (``train_eval --session-minutes``)
    """

    env_id: str
    agent: str
    seed: int
    task: Task
    out: Path
    session_minutes: float | None = None

    def command(self) -> list[str]:
        """:return: The command that goes on from the job's last checkpoint where it has one, else starts it"""
        session = ["--session-minutes", str(self.session_minutes)] if self.session_minutes else []
        if latest_checkpoint(self.out / "checkpoints") is not None:
            return [sys.executable, "-m", "benchmarks.train_eval", "--resume", _from_root(self.out), *session]
        algo, overrides = AGENTS[self.agent]
        settings = [f"{key}={_python_source(value)}" for key, value in {**self.task.overrides, **overrides}.items()]
        return [
            sys.executable, "-m", "benchmarks.train_eval", "--env", self.env_id, "--algo", algo, "--seed", str(self.seed),
            "--steps", str(self.task.steps), "--eval-freq", str(self.task.eval_freq),
            "--eval-episodes", str(self.task.eval_episodes), "--out", _from_root(self.out),
            *(["--max-minutes", str(self.task.max_minutes)] if self.task.max_minutes else []),
            *(["--checkpoint-freq", str(self.task.checkpoint_freq)] if self.task.checkpoint_freq else []), *session,
            "--set", *settings,
        ]  # fmt: skip

    def complete(self) -> bool:
        """
        :return: Whether the run has ended: its summary says so (not one of a ``--session-minutes`` stop, nor one
            written after an evaluation during training)
        """
        summary = self.out / "summary.json"
        # Summaries from before train_eval recorded "complete" are of runs that ended.
        return summary.exists() and json.loads(summary.read_text()).get("complete", True)


def _python_source(value: Any) -> str:
    """
    :return: ``value`` as the source that ``train_eval --set`` reads back (torch activations as ``nn.<Name>``,
        optimizers as ``th.optim.<Name>``)
    """
    if isinstance(value, type) and getattr(nn, value.__name__, None) is value:
        return f"nn.{value.__name__}"
    if isinstance(value, type) and getattr(th.optim, value.__name__, None) is value:
        return f"th.optim.{value.__name__}"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{key!r}: {_python_source(item)}" for key, item in value.items()) + "}"
    return repr(value)


def _from_root(path: Path) -> str:
    """:return: ``path`` relative to the repository root where it lies inside it (jobs run from there)"""
    return str(path.relative_to(ROOT)) if path.is_absolute() and path.is_relative_to(ROOT) else str(path)


def suite_jobs(
    suite: Suite, results: Path, seeds: Iterable[int] | None = None, session_minutes: float | None = None
) -> list[Job]:
    """
    :param suite: The suite
    :param results: Folder of its runs
    :param seeds: Seeds of every task (default: each task's, else the suite's)
    :param session_minutes: Training minutes of each job in this launch (None: until its run ends)
    :return: The suite's jobs
    """
    return [
        Job(env_id, agent, seed, task, results / env_id.replace("/", "_") / agent / f"seed_{seed}", session_minutes)
        for env_id, task in suite.tasks.items()
        for seed in (seeds or task.seeds or suite.seeds)
        for agent in (task.agents or suite.agents)
    ]


def run_job(job: Job) -> Path:
    """Run one job in its own process (one torch thread), unless its run has ended; return its folder."""
    if not job.complete():
        job.out.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        with open(job.out / "stdout.log", "a") as log:  # a resumed job's log goes on
            subprocess.run(job.command(), check=True, env=env, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    return job.out


def launch(
    jobs: list[Job],
    launcher: str = "local",
    workers: int = 2,
    ray_address: str | None = None,
    slurm: dict[str, Any] | None = None,
    submitit_folder: Path = RESULTS / "submitit",
) -> None:
    """
    :param jobs: Jobs to run
    :param launcher: ``local`` (a pool of ``workers`` processes), ``ray`` or ``submitit``
    :param workers: Jobs run at once by the local launcher
    :param ray_address: Address of a running Ray cluster (None: start a local one)
    :param slurm: ``submitit`` executor parameters (``slurm_partition``, ``timeout_min``, ...)
    :param submitit_folder: Where submitit keeps its job logs
    """
    if launcher == "local":
        with ThreadPoolExecutor(workers) as pool:
            for out in pool.map(run_job, jobs):
                print(f"done: {out}", flush=True)
    elif launcher == "ray":
        import ray

        if not ray.is_initialized():
            ray.init(address=ray_address)
        remote_job = ray.remote(num_cpus=1)(run_job)
        for out in ray.get([remote_job.remote(job) for job in jobs]):
            print(f"done: {out}", flush=True)
    elif launcher == "submitit":
        import submitit

        executor = submitit.AutoExecutor(folder=submitit_folder)
        executor.update_parameters(**{"cpus_per_task": 1, "timeout_min": 24 * 60, **(slurm or {})})
        for future in executor.map_array(run_job, jobs):
            print(f"done: {future.result()}", flush=True)
    else:
        raise ValueError(f"Unknown launcher {launcher!r}: use local, ray or submitit.")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("suite", choices=list(SUITES))
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="default: the suite's seeds")
    parser.add_argument("--tasks", nargs="+", default=None, help="run these of the suite's env ids only (default: all)")
    parser.add_argument("--agents", nargs="+", default=None, help="run these of the suite's agents only (default: all)")
    parser.add_argument("--launcher", default="local", choices=["local", "ray", "submitit"])
    parser.add_argument("--workers", type=int, default=2, help="jobs run at once by the local launcher (one core each)")
    parser.add_argument("--ray-address", default=None, help="a running Ray cluster (default: start a local one)")
    parser.add_argument("--slurm-partition", default=None, help="Slurm partition of the submitit launcher")
    parser.add_argument("--report", action="store_true", help="only aggregate the runs that exist")
    parser.add_argument("--results", type=Path, default=None, help="default: benchmarks/results/<suite>")
    parser.add_argument(
        "--session-minutes",
        type=float,
        default=None,
        help="training minutes of each job in this launch; a job stopped there goes on at the next launch",
    )
    args = parser.parse_args()
    suite, results = SUITES[args.suite], args.results or RESULTS / args.suite
    if not args.report:
        slurm = {"slurm_partition": args.slurm_partition} if args.slurm_partition else {}
        jobs = suite_jobs(suite, results, args.seeds, args.session_minutes)
        for name, chosen, known in (("task", args.tasks, suite.tasks), ("agent", args.agents, {j.agent for j in jobs})):
            if chosen and not set(chosen) <= set(known):
                parser.error(f"{args.suite} has no {name} {sorted(set(chosen) - set(known))}: choose among {sorted(known)}.")
        jobs = [j for j in jobs if (not args.tasks or j.env_id in args.tasks) and (not args.agents or j.agent in args.agents)]
        launch(jobs, args.launcher, args.workers, args.ray_address, slurm, results / "submitit")
    print(write_report(suite, results))


if __name__ == "__main__":
    main()
