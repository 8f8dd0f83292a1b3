"""
rl-baselines3-zoo with ContrastiveRL and GCBC: registers ``contrastive_rl`` and ``gcbc``, then runs rl_zoo3's own commands.

    python -m sb3_contrastive.zoo train --algo contrastive_rl --env FetchReach-v4 -conf zoo_hyperparams/contrastive_rl.yml
    python -m sb3_contrastive.zoo enjoy --algo contrastive_rl --env FetchReach-v4 -f logs --exp-id 0 --no-render
    python -m sb3_contrastive.zoo train ... -optimize --storage study.log --study-name crl   # optuna journal file
    python -m sb3_contrastive.zoo record_video --algo contrastive_rl --env FetchReach-v4 -f logs -n 200
    python -m sb3_contrastive.zoo train_offline --env AntMaze_UMaze-v4 -conf zoo_hyperparams/contrastive_rl_offline.yml

``train_offline`` (see ``sb3_contrastive.zoo.offline``) is ours: rl_zoo3 has no offline training.

rl_zoo3 checks ``--algo`` against ``rl_zoo3.ALGOS`` while it parses its arguments, before any plugin
could be imported, so ``python -m rl_zoo3.train --algo contrastive_rl`` cannot work by itself.
"""

import runpy
import sys

import gymnasium as gym
import gymnasium_robotics
import rl_zoo3
from rl_zoo3 import exp_manager, hyperparams_opt, utils

import sb3_contrastive  # registers the package's envs; also put into rl_zoo3's yaml namespaces below
from sb3_contrastive.crl import ContrastiveRL
from sb3_contrastive.gcbc import GCBC
from sb3_contrastive.zoo.offline import train_offline
from sb3_contrastive.zoo.samplers import convert_contrastive_rl_params, sample_contrastive_rl_params

COMMANDS = ("train", "enjoy", "record_video", "train_offline")
ALGO = "contrastive_rl"


def register() -> None:
    """
    Add ContrastiveRL (with its sampler) and GCBC to rl_zoo3's tables (shared dicts, mutated in place), register the
    envs, and make ``sb3_contrastive`` a name in the namespaces where rl_zoo3 evaluates yaml strings
    (``exp_manager``) and ``-params`` values (``utils``), so that e.g.
    ``replay_buffer_class: "sb3_contrastive.EpisodicGoalBuffer"`` resolves.
    """
    gym.register_envs(gymnasium_robotics)
    rl_zoo3.ALGOS[ALGO] = ContrastiveRL
    rl_zoo3.ALGOS["gcbc"] = GCBC
    hyperparams_opt.HYPERPARAMS_SAMPLER[ALGO] = sample_contrastive_rl_params
    hyperparams_opt.HYPERPARAMS_CONVERTER[ALGO] = convert_contrastive_rl_params
    for module in (exp_manager, utils):
        module.sb3_contrastive = sb3_contrastive  # type: ignore[attr-defined]


def main(argv: list[str] | None = None) -> None:
    """
    :param argv: ``[command, *rl_zoo3 arguments]`` (default: ``sys.argv[1:]``)
    """
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in COMMANDS:
        raise SystemExit(f"usage: python -m sb3_contrastive.zoo {{{','.join(COMMANDS)}}} [rl_zoo3 arguments]\n{__doc__}")
    command, arguments = argv[0], argv[1:]
    if command == "train" and not {"-conf", "--conf-file"} & set(arguments):
        raise SystemExit(
            "rl_zoo3 ships no contrastive_rl or gcbc hyperparameters: pass -conf zoo_hyperparams/contrastive_rl.yml "
            "(or zoo_hyperparams/gcbc.yml)"
        )
    register()
    sys.argv = [f"sb3_contrastive.zoo {command}", *arguments]
    if command == "train_offline":
        train_offline(arguments)
    elif command == "train":
        from rl_zoo3.train import train

        train()
    elif command == "enjoy":
        from rl_zoo3.enjoy import enjoy

        enjoy()
    else:  # record_video has no function: it runs as a script
        runpy.run_module("rl_zoo3.record_video", run_name="__main__")
