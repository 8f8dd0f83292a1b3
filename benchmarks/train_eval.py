"""
Train one agent on one goal env with its rl-zoo hyperparameters (plus overrides), evaluate, save, plot.

    python -m benchmarks.train_eval --env FetchPush-v4 [--algo contrastive_rl] [--seed 0] [--steps N] \
        [--set loss='"cpc"' n_envs=4] [--max-minutes M] [--checkpoint-freq N] [--session-minutes M] [--out DIR]
    python -m benchmarks.train_eval --resume DIR [--session-minutes M]   # goes on from the last checkpoint
    python -m benchmarks.train_eval --resume DIR --steps 1000000         # ... to a new budget

``--max-minutes`` is the training budget of the whole run; ``--session-minutes`` stops this process after M
minutes of training with a checkpoint, so that a run longer than a working period goes on with ``--resume``
(which repeats the run's command line, but not its ``--session-minutes``: each process is given its own).

``--algo`` is ``contrastive_rl`` (``zoo_hyperparams/contrastive_rl.yml``), ``sac_her`` or ``td3_her``
(``benchmarks/baselines/``). Writes SB3's ``progress.csv`` and tensorboard events, ``model.zip``,
``evaluations.npz``, ``curve.png`` (deterministic success over training) and ``summary.json`` (with the
command, and the machine and load of each working period) into ``--out`` (default
``benchmarks/results/<env>/seed_<seed>``). The summary and the curve are rewritten after every evaluation, with the
last evaluation's success (``"evaluated": "last evaluation"``), and at the end with the final model's.
"""

import argparse
import ast
import json
import math
import os
import platform
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import gymnasium_robotics
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, ConvertCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    SubprocVecEnv,
    VecEnv,
    VecNormalize,
    VecTransposeImage,
    sync_envs_normalization,
)

from benchmarks.hyperparams import (
    ALGORITHMS,
    ENV_KEYS,
    evaluate_strings,
    load_hyperparams,
    make_action_noise,
    make_wrapper,
    yaml_entry,
)
from sb3_contrastive.common.callbacks import WallClockBudget
from sb3_contrastive.common.checkpoints import ResumableCheckpoint, latest_checkpoint, load_checkpoint
from sb3_contrastive.common.evaluation import GoalDistanceInfo, GoalEvalCallback, evaluate_success
from sb3_contrastive.crl.analysis import transfer_representations

gym.register_envs(gymnasium_robotics)
RUN_FILE = "run.json"  # the command line of a run and its yaml entry, which --resume repeats
VEC_ENV_CLASSES: dict[str, type[VecEnv]] = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}


def machine() -> str:
    """:return: the CPU model, its core count and torch's thread count, for the record of a run"""
    cpuinfo = Path("/proc/cpuinfo")
    lines = cpuinfo.read_text().splitlines() if cpuinfo.exists() else []
    names = [line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")]
    cpu = names[0] if names else platform.processor() or platform.machine()
    return f"{cpu}, {os.cpu_count()} cores, torch {th.__version__} ({th.get_num_threads()} threads)"


def make_envs(
    env_id: str,
    normalize: bool | dict[str, Any],
    gamma: float,
    seed: int,
    n_envs: int = 1,
    vec_env_class: str = "dummy",
    env_wrapper: Any = None,
    env_kwargs: dict[str, Any] | None = None,
) -> tuple[VecEnv, VecEnv]:
    """
    :param env_id: The env
    :param normalize: rl-zoo's ``normalize``: False, True, or ``VecNormalize`` keyword arguments
    :param gamma: Discount of the normalised returns
    :param seed: Seed of the training envs (env ``i`` gets ``seed + i``); the evaluation env gets ``seed + 1000``
    :param n_envs: Number of training envs (rl-zoo's ``n_envs``); evaluation uses one
    :param vec_env_class: ``"dummy"`` (one process) or ``"subproc"`` (one process per training env)
    :param env_wrapper: rl-zoo's ``env_wrapper`` (see ``make_wrapper``), applied to every env
    :param env_kwargs: rl-zoo's ``env_kwargs``: keyword arguments of ``gym.make``, for every env
    :return: The training env and the evaluation env (its normalisation frozen, synced from training; it
        reports the final distance to the goal through ``GoalDistanceInfo``; its images channels first, as SB3
        wraps the training env, so that ``EvalCallback`` sees the same wrappers)
    """
    if vec_env_class not in VEC_ENV_CLASSES:
        raise ValueError(f"Unknown vec_env_class {vec_env_class!r}: choose one of {sorted(VEC_ENV_CLASSES)}.")
    wrap = make_wrapper(env_wrapper)
    kwargs = dict(wrapper_class=wrap, env_kwargs=env_kwargs, monitor_kwargs={"info_keywords": ("is_success",)})
    # Forked workers inherit the registered ids (sb3_contrastive's and gymnasium-robotics').
    vec_env_kwargs = {"start_method": "fork"} if vec_env_class == "subproc" else None
    env = make_vec_env(
        env_id, n_envs, seed, vec_env_cls=VEC_ENV_CLASSES[vec_env_class], vec_env_kwargs=vec_env_kwargs, **kwargs
    )  # type: ignore[arg-type]
    kwargs["wrapper_class"] = lambda e: GoalDistanceInfo(wrap(e) if wrap else e)
    eval_env = make_vec_env(env_id, 1, seed + 1000, vec_env_cls=DummyVecEnv, **kwargs)  # type: ignore[arg-type]
    if normalize:
        kwargs = {"gamma": gamma, **(normalize if isinstance(normalize, dict) else {})}
        env = VecNormalize(env, **kwargs)
        eval_env = VecNormalize(eval_env, **{**kwargs, "training": False, "norm_reward": False})
    space = eval_env.observation_space
    subspaces = space.spaces.values() if isinstance(space, gym.spaces.Dict) else [space]
    if any(is_image_space(s) and not is_image_space_channels_first(s) for s in subspaces):  # type: ignore[arg-type]
        eval_env = VecTransposeImage(eval_env)
    return env, eval_env


def run_settings(
    env_id: str, algo: str = "contrastive_rl", overrides: dict[str, Any] | None = None, entry: dict[str, Any] | None = None
) -> tuple[int, dict[str, Any], dict[str, Any]]:
    """
    :param env_id: Env with an entry in the algorithm's hyperparameter file
    :param algo: A key of ``benchmarks.hyperparams.ALGORITHMS``
    :param overrides: Hyperparameters replacing the yaml's (``policy_kwargs`` are merged into the yaml's)
    :param entry: The yaml entry to start from instead of the file's (a run's recorded one, ``recorded_entry``)
    :return: The entry's ``n_timesteps``, the algorithm's keyword arguments, and the env keys (``ENV_KEYS``)
        that ``make_envs`` takes
    """
    n_timesteps, hyperparams = load_hyperparams(env_id, algo, entry)
    overrides = evaluate_strings(overrides or {})
    if isinstance(overrides.get("policy_kwargs"), dict):  # merged into the yaml's (net_arch stays unless overridden)
        overrides["policy_kwargs"] = {**hyperparams.get("policy_kwargs", {}), **overrides["policy_kwargs"]}
    hyperparams.update(overrides)
    env_settings = {key: hyperparams.pop(key) for key in ENV_KEYS if key in hyperparams}
    return n_timesteps, hyperparams, env_settings


def train_eval(
    env_id: str,
    seed: int,
    out: Path,
    steps: int | None = None,
    overrides: dict[str, Any] | None = None,
    eval_freq: int = 2_500,
    eval_episodes: int = 50,
    algo: str = "contrastive_rl",
    init_from: Path | None = None,
    max_minutes: float | None = None,
    checkpoint_freq: int | None = None,
    resume: bool = False,
    session_minutes: float | None = None,
    device: str = "cpu",
    entry: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """
    :param env_id: Env with an entry in the algorithm's hyperparameter file
    :param seed: Seed of the model and (plus 1000) of the evaluation env
    :param out: Output folder
    :param steps: Env steps (default: the yaml's ``n_timesteps``)
    :param overrides: Hyperparameters replacing the yaml's (``policy_kwargs`` are merged into the yaml's)
    :param eval_freq: Env steps between two evaluations
    :param eval_episodes: Deterministic episodes per evaluation
    :param algo: A key of ``benchmarks.hyperparams.ALGORITHMS``
    :param init_from: A ContrastiveRL zip whose phi and psi towers initialise the model (F.4 transfer)
    :param max_minutes: Wall-clock budget of training: it stops there if ``steps`` are not reached first
    :param checkpoint_freq: Env steps between two resumable checkpoints in ``out/checkpoints`` (None: none)
    :param resume: Continue from the last checkpoint in ``out/checkpoints``, if there is one
    :param session_minutes: Wall-clock budget of training in this process; the run stays resumable
        (with ``checkpoint_freq``, the end is checkpointed)
    :param device: Torch device of training (SB3's ``device``; the benchmarks' timings are on the CPU)
    :param entry: The yaml entry to read instead of the file's (``run_settings``)
    :return: The summary also written to ``summary.json``
    """
    algorithm_class = ALGORITHMS[algo][0]
    n_timesteps, hyperparams, env_settings = run_settings(env_id, algo, overrides, entry)
    steps = steps or n_timesteps
    out.mkdir(parents=True, exist_ok=True)
    env, eval_env = make_envs(env_id, gamma=hyperparams.get("gamma", 0.99), seed=seed, **{"normalize": False, **env_settings})
    hyperparams = make_action_noise(hyperparams, env.action_space.shape[0])
    # EvalCallback counts calls, each of which is one step of every training env. After each evaluation the run's
    # summary and curve are rewritten from it, so that a run killed between checkpoints leaves them up to date.
    callback = GoalEvalCallback(
        eval_env,
        eval_freq=max(eval_freq // env.num_envs, 1),
        n_eval_episodes=eval_episodes,
        log_path=str(out),
        callback_after_eval=ConvertCallback(
            lambda _locals, _globals: bool(write_summary(callback.latest(), final_model=False))
        ),
    )
    checkpoint = latest_checkpoint(out / "checkpoints") if resume else None
    if checkpoint is None:
        model = algorithm_class("MultiInputPolicy", env, seed=seed, verbose=0, device=device, **hyperparams)
        if init_from is not None:
            transfer_representations(model, init_from)
        model.set_logger(configure(str(out), ["csv", "tensorboard"]))
        seconds_before, periods = 0.0, []
    else:
        model, state = load_checkpoint(algorithm_class, checkpoint, env, device=device)
        callback.restore(state["evaluations"])
        seconds_before, periods = state["evaluations"]["seconds_now"][0], state.get("periods", [])
        # A log folder of its own: SB3's CSV logger would truncate the first part's progress.csv.
        model.set_logger(configure(str(out / f"resumed_at_{model.num_timesteps}"), ["csv", "tensorboard"]))
        print(f"Resuming {out} from {checkpoint} at {model.num_timesteps} env steps")
    callbacks: list[BaseCallback] = [callback]
    run_budget = 60 * max_minutes - seconds_before if max_minutes else math.inf
    session_budget = 60 * session_minutes if session_minutes else math.inf
    if min(run_budget, session_budget) < math.inf:
        callbacks.append(WallClockBudget(max(min(run_budget, session_budget), 1e-3), verbose=1))
    # This working period: when it started, from which env step, and the machine and its load (at its end).
    period = {"started": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "from_step": model.num_timesteps, "machine": machine()}

    def run_state() -> dict[str, Any]:
        load = [round(x, 2) for x in os.getloadavg()]
        now = {**period, "to_step": model.num_timesteps, "load_1_5_15_min": load}
        return {"evaluations": callback.history(), "periods": [*periods, now]}

    checkpointer = None
    if checkpoint_freq:
        checkpointer = ResumableCheckpoint(checkpoint_freq, out / "checkpoints", run_state)
        callbacks.append(checkpointer)

    def write_summary(final: dict[str, float], final_model: bool, train_seconds: float | None = None) -> dict[str, Any]:
        """
        :param final: The success measures (``evaluate_success``'s keys) of the final model, or of the last evaluation
        :param final_model: Whether they are the final model's (at the end of this process) or the last evaluation's
        :param train_seconds: The run's seconds of training (default: until now)
        :return: The summary, also written to ``summary.json``, with ``curve.png`` beside it
        """
        train_seconds = seconds_before + time.perf_counter() - start if train_seconds is None else train_seconds
        summary = {
            "env": env_id,
            "algo": algo,
            "seed": seed,
            "steps": model.num_timesteps,
            "n_envs": env.num_envs,
            "device": str(model.device),
            "max_minutes": max_minutes,
            # Whether the run is over (its steps or its wall-clock budget spent), or only this working period (a
            # --session-minutes stop, which --resume goes on from, or a summary written during training).
            "complete": final_model and (model.num_timesteps >= steps or session_budget >= run_budget),
            "overrides": {key: repr(value) for key, value in (overrides or {}).items()},
            # What VecNormalize scaled during training (both False without it).
            "norm_obs": isinstance(env, VecNormalize) and env.norm_obs,
            "norm_reward": isinstance(env, VecNormalize) and env.norm_reward,
            "init_from": None if init_from is None else str(init_from),
            "train_seconds": round(train_seconds, 1),
            "env_steps_per_second": round(model.num_timesteps / train_seconds, 1),
            # What the success keys measured: the final model's own episodes, or the last evaluation's.
            "evaluated": "final model" if final_model else "last evaluation",
            "curve_timesteps": callback.evaluations_timesteps,
            "curve_train_seconds": [round(seconds, 1) for seconds in callback.train_seconds_history],
            "curve_success_any": callback.success_any_history,
            "curve_success_final": [float(np.mean(s, dtype=np.float64)) for s in callback.evaluations_successes],
            "curve_time_at_goal": callback.time_at_goal_history,
            "curve_final_distance": callback.final_distance_history,
            **final,
            "command": shlex.join(["python", "-m", "benchmarks.train_eval", *sys.argv[1:]]),
            "machine": machine(),
            "periods": run_state()["periods"],
        }
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
        fig, ax = plt.subplots(figsize=(5, 3.2))
        ax.plot(summary["curve_timesteps"], summary["curve_success_any"], marker="o", label="any step")
        ax.plot(summary["curve_timesteps"], summary["curve_success_final"], marker="s", label="final step")
        ax.plot(summary["curve_timesteps"], summary["curve_time_at_goal"], marker="^", label="time at goal")
        ax.set(
            xlabel="env steps",
            ylabel="success rate",
            ylim=(-0.02, 1.02),
            title=f"{algorithm_class.__name__} on {env_id} (seed {seed})",
        )
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "curve.png", dpi=120)
        plt.close(fig)
        return summary

    start = time.perf_counter()
    model.learn(
        max(steps - model.num_timesteps, 0), callback=callbacks, progress_bar=True, reset_num_timesteps=checkpoint is None
    )
    train_seconds = seconds_before + time.perf_counter() - start
    if checkpointer is not None:
        checkpointer.save()  # the end too: the finished run's model, buffer and history together
    model.save(out / "model")
    if isinstance(env, VecNormalize):
        env.save(str(out / "vecnormalize.pkl"))
        sync_envs_normalization(env, eval_env)

    # SB3 rebuilds a HerReplayBuffer on load and needs the env for it.
    final = evaluate_success(
        algorithm_class.load(out / "model", env=eval_env, device=device), eval_env, n_eval_episodes=eval_episodes
    )
    return write_summary(final, final_model=True, train_seconds=train_seconds)


def parse_overrides(pairs: list[str]) -> dict[str, Any]:
    """
    :param pairs: ``key=value`` strings, values as Python literals (``loss='"cpc"'``, ``batch_size=512``)
    :return: The overrides
    """
    overrides = {}
    for pair in pairs:
        key, _, value = pair.partition("=")
        try:
            overrides[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            overrides[key] = value  # a bare string, e.g. loss=cpc
    return overrides


def make_parser(env_id: str | None = None, description: str | None = None) -> argparse.ArgumentParser:
    """
    :param env_id: Default of ``--env`` (required when None)
    :param description: Help text of the command
    :return: The command line of ``train_eval``, which a run's ``run.json`` records
    """
    parser = argparse.ArgumentParser(description=description or __doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default=env_id, help="required unless --resume")
    parser.add_argument("--algo", default="contrastive_rl", choices=list(ALGORITHMS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        help="env steps (default: the yaml's n_timesteps; with --resume: the run's new budget)",
    )
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="hyperparameter overrides")
    parser.add_argument("--eval-freq", type=int, default=2_500)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--init-from", type=Path, default=None, help="a ContrastiveRL zip: initialise phi and psi from it")
    parser.add_argument("--max-minutes", type=float, default=None, help="wall-clock budget of training")
    parser.add_argument("--checkpoint-freq", type=int, default=None, help="env steps between resumable checkpoints")
    parser.add_argument("--resume", type=Path, default=None, metavar="DIR", help="continue the run of folder DIR")
    parser.add_argument(
        "--session-minutes", type=float, default=None, help="training minutes of this process (--resume does not repeat it)"
    )
    parser.add_argument("--device", default="cpu", help="torch device of training: cpu, cuda or auto (SB3's)")
    parser.add_argument("--out", type=Path, default=None)
    return parser


def recorded_argv(run_dir: Path) -> list[str]:
    """
    :param run_dir: The ``--out`` folder of a ``train_eval`` run
    :return: The command-line arguments it was started with (its ``run.json``)
    """
    run_file = run_dir / RUN_FILE
    if not run_file.exists():
        raise SystemExit(f"{run_dir} holds no {RUN_FILE}: pass the --out folder of a train_eval run.")
    return json.loads(run_file.read_text())["argv"]


def without_option(argv: list[str], option: str) -> list[str]:
    """
    :param argv: Command-line arguments
    :param option: An option that takes one value, e.g. ``"--steps"``
    :return: The arguments without that option and its value
    """
    kept, skip = [], False
    for argument in argv:
        if skip:
            skip = False
        elif argument == option:
            skip = True
        else:
            kept.append(argument)
    return kept


def recorded_entry(run_dir: Path) -> dict[str, Any] | None:
    """
    :param run_dir: The ``--out`` folder of a ``train_eval`` run
    :return: The yaml entry it started with (its ``run.json``), None for a run that recorded none
    """
    return json.loads((run_dir / RUN_FILE).read_text()).get("entry")


def main(env_id: str | None = None, results_name: str | None = None, description: str | None = None) -> None:
    """
    :param env_id: Default of ``--env`` (required when None)
    :param results_name: Folder under ``benchmarks/results`` of the default ``--out`` (default: the env id)
    :param description: Help text of the command
    """
    parser = make_parser(env_id, description)
    args = parser.parse_args()
    entry = None
    if args.resume is not None:
        session_minutes, steps = args.session_minutes, args.steps
        sys.argv = [sys.argv[0], *recorded_argv(args.resume)]
        if steps is not None:  # a new budget for the run (a rung that won goes on): the rest of its command stays
            sys.argv = [sys.argv[0], "--steps", str(steps), *without_option(sys.argv[1:], "--steps")]
        # The yaml entry the run started with, whatever the file says now: its envs are rebuilt from it.
        entry = recorded_entry(args.resume)
        args = parser.parse_args(sys.argv[1:])
        # A working period's length is its own process's: --resume does not repeat the recorded one.
        args.out, resume, args.session_minutes = args.out or args.resume, True, session_minutes
    elif args.env is None:
        parser.error("--env is required (or --resume DIR)")
    else:
        resume = False
    entry = entry or yaml_entry(args.env, args.algo)
    out = args.out or Path("benchmarks/results") / (results_name or args.env.replace("/", "_")) / f"seed_{args.seed}"
    out.mkdir(parents=True, exist_ok=True)
    (out / RUN_FILE).write_text(json.dumps({"argv": sys.argv[1:], "entry": entry}))
    summary = train_eval(
        args.env,
        args.seed,
        out,
        args.steps,
        parse_overrides(args.set),
        args.eval_freq,
        args.eval_episodes,
        args.algo,
        args.init_from,
        args.max_minutes,
        args.checkpoint_freq,
        resume,
        args.session_minutes,
        args.device,
        entry,
    )
    print(
        f"{args.env}: success {summary['success_final']:.2f} (final step), {summary['success_any']:.2f} (any step) over "
        f"{args.eval_episodes} deterministic episodes after {summary['steps']} steps in {summary['train_seconds']:.0f} s; "
        f"model saved to {out / 'model.zip'}"
    )


if __name__ == "__main__":
    main()
