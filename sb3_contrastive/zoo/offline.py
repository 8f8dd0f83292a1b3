"""
Offline training in rl-zoo's layout, for what rl_zoo3 itself has no command for:

    python -m sb3_contrastive.zoo train_offline --env AntMaze_UMaze-v4 -conf zoo_hyperparams/contrastive_rl_offline.yml \\
        [--dataset D4RL/antmaze/umaze-v1 | --dataset episodes.npz] [-n 1000000] [-f logs] [--seed 0] [-params key:value ...]

The yaml entry is rl-zoo style (``n_timesteps`` counts gradient steps; ``dataset`` names the default
dataset; ``n_envs`` and ``vec_env_class`` build the env, whose buffer has a column per env). The run folder
is ``<folder>/contrastive_rl/<env>_<id>/`` with ``<env>.zip``, ``evaluations.npz``, ``best_model.zip`` and
``<env>/config.yml``, so rl_zoo3's ``enjoy`` evaluates it like any other run.
"""

import argparse
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import yaml
from rl_zoo3 import exp_manager
from rl_zoo3.utils import StoreDict, get_latest_run_id
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_contrastive.crl import ContrastiveRL

ALGO = "contrastive_rl"
# Keys of the yaml entry that are not arguments of ContrastiveRL; the env keys build the env, as in rl_zoo3.
ENTRY_ONLY = ("n_timesteps", "policy", "dataset", "monitor_kwargs", "n_envs", "vec_env_class")


def read_entry(conf_file: str | os.PathLike, env_id: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """
    :param conf_file: rl-zoo style yaml file
    :param env_id: The entry to read
    :param overrides: Values replacing the entry's (``-params``)
    :return: The entry, with ``policy_kwargs`` evaluated in rl_zoo3's namespace (as its ``train`` does)
    """
    entries = yaml.safe_load(Path(conf_file).read_text())
    if env_id not in entries:
        raise KeyError(f"{conf_file} has no entry for {env_id}; its entries are {sorted(entries)}.")
    entry = {**entries[env_id], **(overrides or {})}
    if isinstance(entry.get("policy_kwargs"), str):
        entry["policy_kwargs"] = eval(entry["policy_kwargs"], vars(exp_manager))
    return entry


def train_offline(argv: list[str]) -> Path:
    """
    :param argv: Command-line arguments (see the module's help)
    :return: The run folder
    """
    parser = argparse.ArgumentParser(
        "sb3_contrastive.zoo train_offline", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--env", required=True, help="env id, also the yaml entry")
    parser.add_argument("-conf", "--conf-file", required=True, help="yaml file of offline entries")
    parser.add_argument("--dataset", default=None, help="local Minari dataset id or .npz file (default: the entry's)")
    parser.add_argument("-n", "--n-timesteps", type=int, default=-1, help="gradient steps (default: the entry's)")
    parser.add_argument("-f", "--log-folder", default="logs")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-freq", type=int, default=25_000, help="gradient steps between evaluations (-1: none)")
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("-tb", "--tensorboard-log", default=None)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--progress", action="store_true", help="show a progress bar")
    parser.add_argument(
        "-params", "--hyperparams", nargs="+", action=StoreDict, default={}, help="overrides, e.g. batch_size:256"
    )
    args = parser.parse_args(argv)

    entry = read_entry(args.conf_file, args.env, args.hyperparams)
    dataset = args.dataset or entry.get("dataset")
    if dataset is None:
        raise SystemExit(f"The entry {args.env} names no dataset: pass --dataset <Minari id or .npz file>.")
    n_timesteps = args.n_timesteps if args.n_timesteps > 0 else int(entry["n_timesteps"])
    algo_folder = Path(args.log_folder) / ALGO
    env_name = args.env.replace("/", "-")
    run = algo_folder / f"{env_name}_{get_latest_run_id(str(algo_folder), args.env) + 1}"
    (run / env_name).mkdir(parents=True, exist_ok=True)
    (run / env_name / "config.yml").write_text(
        yaml.dump({**entry, "policy_kwargs": repr(entry.get("policy_kwargs", {})), "dataset": str(dataset)})
    )

    monitor_kwargs = (
        eval(entry["monitor_kwargs"]) if isinstance(entry.get("monitor_kwargs"), str) else entry.get("monitor_kwargs", {})
    )
    hyperparams = {key: value for key, value in entry.items() if key not in ENTRY_ONLY}
    # The buffer has a column per env (the dataset's episodes are spread over them); online steps use them all.
    env = make_vec_env(
        args.env,
        n_envs=int(entry.get("n_envs", 1)),
        seed=args.seed,
        monitor_kwargs=monitor_kwargs,
        vec_env_cls=SubprocVecEnv if entry.get("vec_env_class") == "subproc" else DummyVecEnv,
    )
    model = ContrastiveRL(
        entry.get("policy", "MultiInputPolicy"),
        env,
        seed=args.seed,
        tensorboard_log=args.tensorboard_log,
        device=args.device,
        verbose=1,
        **hyperparams,
    )
    model.load_dataset(dataset)
    callback = None
    if args.eval_freq > 0:
        eval_env = Monitor(gym.make(args.env), **monitor_kwargs)
        callback = EvalCallback(
            eval_env,
            eval_freq=args.eval_freq,
            n_eval_episodes=args.eval_episodes,
            log_path=str(run),
            best_model_save_path=str(run),
        )
    model.learn_offline(n_timesteps, callback=callback, tb_log_name=f"{env_name}_offline", progress_bar=args.progress)
    model.save(run / env_name)
    print(f"Saved the model to {run / env_name}.zip")
    return run
