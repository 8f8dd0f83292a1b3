"""
The report of a suite's runs: ``table.md`` (success over the zero-action floor, milestones, steps, wall time,
commands, machines) and the curve figures, in the suite's results folder.
"""

import itertools
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from benchmarks.suites import Suite

ROOT = Path(__file__).resolve().parents[1]


def _mean_std(values: list[float]) -> str:
    return f"{np.mean(values):.2f} ± {np.std(values):.2f}" if len(values) > 1 else f"{values[0]:.2f}"


def _steps_to(summaries: list[dict[str, Any]], level: float) -> str:
    """:return: Mean over seeds of the first evaluation's env steps at ``level`` any-step success ("-" if one never does)"""
    first = [
        next((t for t, success in zip(s["curve_timesteps"], s["curve_success_any"], strict=True) if success >= level), None)
        for s in summaries
    ]
    if None in first:
        return f"- ({sum(t is not None for t in first)} of {len(first)} seeds)"
    return f"{np.mean(first):.0f}"


def _steps_range(summaries: list[dict[str, Any]]) -> str:
    """:return: The runs' env steps, or their range where a wall-clock budget stopped them at different steps"""
    steps = sorted(s["steps"] for s in summaries)
    return str(steps[0]) if steps[0] == steps[-1] else f"{steps[0]}-{steps[-1]}"


def floor_file(results: Path, env_id: str, seed: int | str) -> Path:
    """
    :param seed: The runs' seed (``"*"``: a pattern for every seed's)
    :return: Where ``benchmarks.zero_action``'s output goes: the never-moving policy's success on a seed's evaluation episodes
    """
    return results / f"zero_action_{env_id.replace('/', '_')}_seed_{seed}.json"


def _over_floor(summaries: list[dict[str, Any]], floors: dict[int, list[float]], n: int = 5) -> str:
    """
    :return: Mean over seeds of the any-step success minus the zero-action floor on the same episodes, over the
        first and the last ``n`` evaluations of each run ("-" where no seed has its floor, or no evaluation yet)
    """
    over = [
        np.subtract(s["curve_success_any"], floors[s["seed"]][: len(s["curve_success_any"])])
        for s in summaries
        if s["curve_success_any"] and len(floors.get(s["seed"], [])) >= len(s["curve_success_any"])
    ]
    if not over:
        return "-"
    first, last = np.mean([o[:n].mean() for o in over]), np.mean([o[-n:].mean() for o in over])
    seeds = "" if len(over) == len(summaries) else f" ({len(over)} of {len(summaries)} seeds)"
    return f"{first:+.2f} / {last:+.2f}{seeds}"


def _over_floor_by_minutes(summaries: list[dict[str, Any]], floors: dict[int, list[float]], max_minutes: float) -> list[str]:
    """
    :return: For each third of the wall-clock budget, in training minutes, the mean over seeds of each seed's mean
        any-step success minus the zero-action floor at the evaluations in that third (the last also holds the
        evaluation made as the budget ran out); "-" where a seed has no floor or no evaluation there
    """
    edges = np.linspace(0.0, max_minutes, 4)
    edges[-1] = np.inf
    cells = []
    for lo, hi in itertools.pairwise(edges):
        means = []
        for s in summaries:
            minutes, success = np.asarray(s.get("curve_train_seconds", [])) / 60, np.asarray(s["curve_success_any"])
            floor = floors.get(s["seed"], [])
            inside = np.flatnonzero((minutes >= lo) & (minutes < hi))
            if len(minutes) != len(success) or not len(inside) or len(floor) <= inside[-1]:
                break
            means.append(np.mean(success[inside] - np.asarray(floor)[inside]))
        cells.append(f"{np.mean(means):+.2f}" if len(means) == len(summaries) else "-")
    return cells


def _at_milestones(summaries: list[dict[str, Any]], milestones: Iterable[int]) -> list[str]:
    """
    :return: For each milestone, the mean over seeds of the evaluation at that env step: any-step / final-step
        success, time at goal and final distance to the goal ("-" where a seed has not evaluated there yet)
    """
    cells = []
    for step in milestones:
        rows = []
        for s in summaries:
            if step not in s["curve_timesteps"]:
                break
            i = s["curve_timesteps"].index(step)
            rows.append([s[key][i] if len(s.get(key, [])) > i else np.nan for key in MILESTONE_CURVES])
        cells.append("-" if len(rows) < len(summaries) else " / ".join(f"{v:.2f}" for v in np.mean(rows, axis=0)))
    return cells


MILESTONE_CURVES = ("curve_success_any", "curve_success_final", "curve_time_at_goal", "curve_final_distance")
# The curves that the report plots, one row of panels each, and their axis labels.
CURVE_METRICS = {"curve_success_any": "success rate (any step)", "curve_success_final": "success rate (final step)"}


def floor_curve(
    floors: dict[int, list[float]], runs: dict[str, list[dict[str, Any]]], eval_freq: int
) -> tuple[np.ndarray, np.ndarray]:
    """
    The zero-action floor to draw beside a task's curves: its mean over the seeds' floors, at the evaluations that
    the task's longest run reached (a floor file may hold more, written for another suite's runs on the same
    episodes, and a wall-clock budget ends runs before their ``steps``).

    :param floors: Seed -> the floor's any-step success at each evaluation
    :param runs: Agent -> the summaries of its runs on the task
    :param eval_freq: Env steps between two evaluations
    :return: The env steps of the evaluations and the floor there
    """
    n_evaluations = max(len(summary["curve_timesteps"]) for summaries in runs.values() for summary in summaries)
    n_points = min(n_evaluations, *(len(floor) for floor in floors.values()))
    return np.arange(1, n_points + 1) * eval_freq, np.mean([floor[:n_points] for floor in floors.values()], axis=0)


def plot_seeds(ax: plt.Axes, summaries: list[dict[str, Any]], key: str, x_key: str, scale: float, label: str) -> None:
    """
    Draw one agent's seeds: their mean and std where every seed has evaluated, and each longer run's remainder on
    its own (thin, in the mean's colour). Runs stopped by a wall-clock budget evaluate different numbers of times.

    :param ax: The axes
    :param summaries: The seeds' ``summary.json`` contents
    :param key: The curve to draw (``curve_success_any``, ...)
    :param x_key: The curve of its x values (``curve_timesteps`` or ``curve_train_seconds``)
    :param scale: Factor of the x values (1/60: seconds to minutes)
    :param label: The mean's legend label
    """
    n_points = min(len(s[key]) for s in summaries)
    curves = np.array([s[key][:n_points] for s in summaries])
    mean, std = curves.mean(0), curves.std(0)
    x = np.mean([s[x_key][:n_points] for s in summaries], axis=0) * scale
    (line,) = ax.plot(x, mean, label=label)
    ax.fill_between(x, np.clip(mean - std, 0, 1), np.clip(mean + std, 0, 1), alpha=0.15)
    for s in summaries:
        if len(s[key]) > n_points:
            rest = slice(n_points - 1, None)
            ax.plot(np.array(s[x_key][rest]) * scale, s[key][rest], color=line.get_color(), linewidth=0.8, alpha=0.6)


def write_report(suite: Suite, results: Path) -> str:
    """
    Aggregate the summaries of a suite into ``table.md`` and one ``curves_<env>.png`` per task.

    :param suite: The suite
    :param results: Its results folder
    :return: The markdown table
    """
    columns = ["task", "agent", "seeds", "steps", "success (final step)", "success (any step)", "time at goal",
               "wall time (s)", "env steps to 0.9 (any step)",
               "any step over the zero-action floor, first / last 5 evaluations"]  # fmt: skip
    lines = ["| " + " | ".join(columns) + " |", "|" + " --- |" * len(columns)]
    milestone_lines: list[str] = []
    # Tasks on a wall-clock budget are also read by training minutes: their runs end at different env steps.
    minutes_lines: list[str] = []
    milestones = sorted({step for task in suite.tasks.values() for step in task.milestones})
    commands, machines = [], set()
    for env_id, task in suite.tasks.items():
        runs = {
            agent: [
                json.loads(p.read_text())
                for p in sorted((results / env_id.replace("/", "_") / agent).glob("seed_*/summary.json"))
            ]
            for agent in task.agents or suite.agents
        }
        runs = {agent: summaries for agent, summaries in runs.items() if summaries}
        if not runs:  # no figure of empty axes for a task none of whose jobs has run here
            continue
        # Any-step (top) and final-step (bottom) success against env steps and, where the runs recorded it, against
        # training wall-clock seconds.
        fig, axes = plt.subplots(len(CURVE_METRICS), 2, figsize=(11, 3.4 * len(CURVE_METRICS)), squeeze=False)
        # The never-moving policy on each seed's evaluation episodes, where benchmarks.zero_action has written it.
        floors = {
            int(path.stem.rsplit("_", 1)[1]): json.loads(path.read_text())
            for path in results.glob(floor_file(results, env_id, "*").name)
        }
        for agent, summaries in runs.items():
            final, any_step = [s["success_final"] for s in summaries], [s["success_any"] for s in summaries]
            # Runs made before time at goal was measured lack it.
            at_goal = [s["time_at_goal"] for s in summaries if "time_at_goal" in s]
            # Runs that a working period stopped (--session-minutes) count, marked: their next launch goes on.
            in_progress = sum(not s.get("complete", True) for s in summaries)
            seeds = f"{len(summaries)}" + (f" ({in_progress} in progress)" if in_progress else "")
            lines.append(
                f"| {env_id} | {agent} | {seeds} | {_steps_range(summaries)} "
                f"| {_mean_std(final)} | {_mean_std(any_step)} | {_mean_std(at_goal) if at_goal else '-'} "
                f"| {np.mean([s['train_seconds'] for s in summaries]):.0f} "
                f"| {_steps_to(summaries, 0.9)} | {_over_floor(summaries, floors)} |"
            )
            if task.milestones:
                milestone_lines.append(f"| {env_id} | {agent} | " + " | ".join(_at_milestones(summaries, milestones)) + " |")
            if task.max_minutes:
                cells = [f"{task.max_minutes:g}", *_over_floor_by_minutes(summaries, floors, task.max_minutes)]
                minutes_lines.append(f"| {env_id} | {agent} | " + " | ".join(cells) + " |")
            commands.append(summaries[0].get("command", "").replace(f"{ROOT}/", ""))
            machines.update(s["machine"] for s in summaries if "machine" in s)
            x_keys = {"curve_timesteps": 1.0}
            if all("curve_train_seconds" in s for s in summaries):
                x_keys["curve_train_seconds"] = 1 / 60
            for row, key in zip(axes, CURVE_METRICS, strict=True):
                for ax, (x_key, scale) in zip(row, x_keys.items(), strict=False):
                    plot_seeds(ax, summaries, key, x_key, scale, label=f"{agent} ({len(summaries)} seeds)")
        if floors:
            label = f"zero action (same episodes, {len(floors)} seeds)"
            axes[0, 0].plot(*floor_curve(floors, runs, task.eval_freq), color="grey", linestyle="--", label=label)
        for row, ylabel in zip(axes, CURVE_METRICS.values(), strict=True):
            for ax, xlabel in zip(row, ["env steps", "training wall-clock (minutes, mean over seeds)"], strict=True):
                ax.set(xlabel=xlabel, ylabel=ylabel, ylim=(-0.02, 1.02), title=env_id)
                ax.grid(alpha=0.3)
                if ax.get_legend_handles_labels()[0]:  # the wall-clock axes are empty where runs did not record it
                    ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(results / f"curves_{env_id.replace('/', '_')}.png", dpi=120)
        plt.close(fig)
    if milestone_lines:
        header = ["task", "agent", *(f"{step:,} steps" for step in milestones)]
        lines += ["", "Any-step / final-step success / time at goal / final distance to the goal, at each milestone:", ""]
        lines += ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header), *milestone_lines]
    if minutes_lines:
        header = ["task", "agent", "budget (minutes)", "first third", "second third", "last third"]
        lines += ["", "Any-step success over the zero-action floor by thirds of the training minutes (mean over seeds):", ""]
        lines += ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header), *minutes_lines]
    if machines:
        lines += ["", "Machines: " + "; ".join(sorted(machines))]
    if any(commands):
        lines += ["", "One job's command per (task, agent), seed aside:", "", *(f"    {c}" for c in commands if c)]
    table = "\n".join(lines) + "\n"
    (results / "table.md").write_text(table)
    if suite.distance_figure:
        _draw_final_distances(suite, results)
    return table


def final_distances(suite: Suite, results: Path) -> dict[str, list[tuple[int, float, float, int]]]:
    """
    :return: Per agent, for each task (its index in ``suite.tasks``) with runs: the mean and std over seeds of the final
        model's distance to the goal, and the number of seeds
    """
    points: dict[str, list[tuple[int, float, float, int]]] = {}
    for agent in suite.agents:
        for index, env_id in enumerate(suite.tasks):
            paths = sorted((results / env_id.replace("/", "_") / agent).glob("seed_*/summary.json"))
            distances = [json.loads(path.read_text())["final_distance"] for path in paths]
            if distances:
                points.setdefault(agent, []).append(
                    (index, float(np.mean(distances)), float(np.std(distances)), len(distances))
                )
    return points


def _draw_final_distances(suite: Suite, results: Path) -> None:
    """``final_distance.png``: each agent's final distance to the goal (mean and std over seeds) across the tasks."""
    fig, ax = plt.subplots(figsize=(6, 3.6))
    names = [env_id.split("/")[-1] for env_id in suite.tasks]
    for agent, points in final_distances(suite, results).items():
        x, mean, std, n = (np.array(column) for column in zip(*points, strict=True))
        seeds = f"{n.min()}" if n.min() == n.max() else f"{n.min()}-{n.max()}"
        ax.errorbar(x, mean, yerr=std, marker="o", capsize=3, label=f"{agent} ({seeds} seeds)")
    ax.set_xticks(range(len(names)), names, rotation=15, fontsize=7)
    ax.set(ylabel="final distance to the goal (lower is better)", title="final model, deterministic episodes")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(results / "final_distance.png", dpi=120)
    plt.close(fig)
