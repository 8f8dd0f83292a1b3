"""
The success of a policy that never moves, on the very evaluation episodes ``train_eval`` runs: the floor that a
learning curve must rise above (on FetchPush the block starts near its goal in 4-14 % of the episodes).

    python -m benchmarks.zero_action --env FetchPush-v4 --evaluations 20 --eval-episodes 50 --seed 0 \
        > benchmarks/results/fetch_push/zero_action_FetchPush-v4_seed_0.json

The suite's report draws ``<suite folder>/zero_action_<env id, / as _>_seed_<seed>.json`` (mean over the seeds
that have one) and subtracts each seed's floor from that seed's curve.

``train_eval`` evaluates on one env seeded ``seed + 1000`` and never reseeds it; each evaluation starts with a
reset (``evaluate_policy``), then plays ``eval_episodes`` episodes. A policy whose actions are all 0 is run the
same way, so it sees the same episodes. Prints a JSON list: any-step success of each evaluation.
"""

import argparse
import json

import gymnasium as gym
import gymnasium_robotics
import numpy as np
from stable_baselines3.common.env_util import make_vec_env

import sb3_contrastive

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="FetchPush-v4")
    parser.add_argument("--evaluations", type=int, default=20)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(json.dumps(zero_action_success(args.env, args.evaluations, args.eval_episodes, args.seed)))


if __name__ == "__main__":
    main()
