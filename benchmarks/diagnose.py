"""
Diagnose a trained goal-reaching agent on held-out episodes: where the object goes, whether the gripper reaches
it, and, for ContrastiveRL, how well the critic tells each state's future goals from other goals.

    python -m benchmarks.diagnose --run DIR [--model ZIP] [--episodes 50] [--seed 10000] [--group 16] [--out FILE]
        [--set KEY=VALUE ...]

``DIR`` is a ``train_eval`` run folder: its ``run.json`` gives the env, the agent and the overrides (``--set`` replaces
some in the held-out episodes, e.g. ``env_wrapper`` to act under another commanded goal), and its
``vecnormalize.pkl`` is used where there is one. The episodes are deterministic, from resets (``--seed``) that
neither training nor evaluation used. Writes ``DIR/diagnosis.json`` (or ``--out``) and prints it.

- **Object** (needs the gripper's and the object's slots in the ``observation`` vector: ``LAYOUTS`` has them for
  the Fetch manipulation and sawyer tasks; ``--gripper 0:3 --object 3:6`` gives them for others): the object's
  distance to its target at the start, closest and at the end, the share of episodes in which it moved, came
  closer, was at the goal and left it again, fell below the table, and in which the gripper came within
  ``--reach-radius`` of it.
- **Critic** (ContrastiveRL): the logits of batches drawn as training draws them (future goals at the model's
  ``gamma``, the other rows' goals as negatives) from the held-out episodes, and from the run's last checkpoint's
  replay buffer (the data it trained on) beside them: positive and negative logits, their gap, and the binary and
  categorical accuracies (chance: ``1 / batch_size``; ``episode_chance_categorical``: the accuracy of a critic that
  only tells episodes apart and ranks the futures of one at random). A batch of the whole buffer draws its negatives from
  thousands of episodes, one of the held-out episodes from ``--episodes``, where more of them share the positive's
  episode and are harder to tell apart; so the buffer is also scored on as many of its own episodes, drawn at random
  (``training_episodes``): that score and the held-out one differ by what the critic has memorised, not by the
  pool. Both are scored again on grouped batches (``grouped``: ``--group`` transitions of each episode, as
  ``transitions_per_episode`` trains), where ``--group - 1`` of a row's negatives share its episode: its accuracy
  over ``episode_chance_categorical`` is how well the critic ranks one episode's futures.
- **At the goal** (ContrastiveRL, with the object's slots): at the first state of each held-out episode with the
  object at its goal, the critic's logit ``f(s, a, g)`` of the action the policy takes there against that of
  stopping (the zero action: Fetch's and sawyer's actions move the hand by a displacement), under the episode's
  goal; and, for a goal with the gripper's slots (a whole-state goal), how far they put the gripper from the
  object's target and from where the gripper is at that moment.
"""

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_pkl
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

from benchmarks.hyperparams import ALGORITHMS
from benchmarks.train_eval import make_envs, make_parser, parse_overrides, recorded_argv, recorded_entry, run_settings
from sb3_contrastive.common.buffers import EpisodicGoalBuffer
from sb3_contrastive.common.checkpoints import latest_checkpoint
from sb3_contrastive.common.datasets import Episode, collect_episodes
from sb3_contrastive.crl import ContrastiveRL
from sb3_contrastive.crl.losses import logit_separation

# The slots of the gripper's and the object's xyz in each task's "observation" vector (gymnasium-robotics'
# Fetch: grip_pos then object_pos; sb3_contrastive's sawyer: hand xyz, gripper opening, object xyz).
LAYOUTS = {
    "FetchPush": (slice(0, 3), slice(3, 6)),
    "FetchSlide": (slice(0, 3), slice(3, 6)),
    "FetchPickAndPlace": (slice(0, 3), slice(3, 6)),
    "sb3_contrastive/SawyerPush": (slice(0, 3), slice(4, 7)),
    "sb3_contrastive/SawyerBin": (slice(0, 3), slice(4, 7)),
}
SUCCESS_KEY = "is_success"


def parse_slice(text: str) -> slice:
    """:return: the slice of ``"start:stop"``"""
    start, _, stop = text.partition(":")
    try:
        return slice(int(start), int(stop))
    except ValueError:
        raise ValueError(f"{text!r} is not a slot: write it as start:stop, e.g. 3:6.") from None


def object_metrics(
    episode: Episode,
    gripper: slice,
    obj: slice,
    success_slot: slice = slice(None),
    reach_radius: float = 0.05,
    table_drop: float = 0.05,
    moved: float = 0.02,
) -> dict[str, float]:
    """
    Where the object went in one episode.

    :param episode: An episode of ``collect_episodes`` with ``info_keys=("is_success",)``
    :param gripper: Slot of the gripper's xyz in the ``observation`` vector
    :param obj: Slot of the object's xyz in the ``observation`` vector
    :param success_slot: Slot of the object's target in ``desired_goal`` (a ``StateGoalWrapper``'s ``success_slot``)
    :param reach_radius: Distance (m) between gripper and object that counts as reaching it
    :param table_drop: Fall (m) below the object's starting height that counts as leaving the table
    :param moved: Displacement (m) that counts as moving the object, and as coming closer to the target
    :return: ``start_distance``, ``closest_distance``, ``final_distance`` (object to target, m); and 0/1 flags:
        ``moved`` (the object), ``came_closer`` (at some step, by ``moved``), ``reached`` (success at some step),
        ``left_goal`` (reached, and not at the goal at the end), ``left_table``, ``gripper_reached``; and
        ``closest_gripper_distance`` (m)
    """
    observation = episode.observations["observation"]
    objects, grippers = observation[:, obj], observation[:, gripper]
    target = episode.observations["desired_goal"][0][success_slot]
    distance = np.linalg.norm(objects - target, axis=1)
    if not episode.infos or SUCCESS_KEY not in episode.infos:
        raise ValueError(f"The episode holds no {SUCCESS_KEY!r} infos: collect it with info_keys=({SUCCESS_KEY!r},).")
    success = np.asarray(episode.infos[SUCCESS_KEY], dtype=bool)
    gripper_distance = np.linalg.norm(grippers - objects, axis=1)
    return {
        "start_distance": float(distance[0]),
        "closest_distance": float(distance.min()),
        "final_distance": float(distance[-1]),
        "moved": float(np.linalg.norm(objects - objects[0], axis=1).max() > moved),
        "came_closer": float(distance.min() < distance[0] - moved),
        "reached": float(success.any()),
        "left_goal": float(success.any() and not success[-1]),
        "left_table": float(objects[:, 2].min() < objects[0, 2] - table_drop),
        "gripper_reached": float(gripper_distance.min() < reach_radius),
        "closest_gripper_distance": float(gripper_distance.min()),
    }


def at_goal_metrics(
    model: ContrastiveRL,
    episodes: list[Episode],
    gripper: slice,
    obj: slice,
    success_slot: slice = slice(None),
    normalizer: VecNormalize | None = None,
) -> dict[str, float] | None:
    """
    :param model: A ContrastiveRL model
    :param episodes: Its episodes, collected with ``info_keys=("is_success",)``
    :param gripper: Slot of the gripper's xyz in the ``observation`` vector
    :param obj: Slot of the object's xyz in the ``observation`` vector
    :param success_slot: Slot of the object's target in ``desired_goal``
    :param normalizer: The run's ``VecNormalize``, whose statistics the model reads its observations through
    :return: Over the episodes whose object reaches the goal with a step left (None where none does): ``at_goal``
        (their share), the first critic's mean logits of the policy's next action (``logit_policy``) and of the
        zero action (``logit_stop``) there, ``policy_over_stop`` (the share with the policy's the higher), and for a
        goal as long as the observation (whole-state): ``gripper_slot_to_target`` (m, the goal's gripper slots to the
        object's target) and ``gripper_to_gripper_slot`` (m, the gripper to them)
    """
    states, actions = [], []
    for episode in episodes:
        # infos[t] follows action t: the state after it is t + 1, and action t + 1 is the one the policy takes there.
        reached = np.flatnonzero(np.asarray(episode.infos[SUCCESS_KEY], dtype=bool)[:-1])  # type: ignore[index]
        if len(reached):
            states.append({key: value[reached[0] + 1] for key, value in episode.observations.items()})
            actions.append(episode.actions[reached[0] + 1])
    if not states:
        return None
    obs = {key: np.stack([state[key] for state in states]) for key in states[0]}
    goal_key = model.policy.goal_key
    model.policy.set_training_mode(False)
    with th.no_grad():
        tensors, _ = model.policy.obs_to_tensor(normalizer.normalize_obs(obs) if normalizer else obs)
        critic_input = model.policy.critic_input(model.policy.state(tensors), tensors[goal_key])  # type: ignore[arg-type]
        psi = model.critic.psi({goal_key: tensors[goal_key]})  # type: ignore[index]

        def logits(env_actions: np.ndarray) -> np.ndarray:
            scaled = th.as_tensor(model.policy.scale_action(env_actions), dtype=th.float32)
            return model.critic.logits(model.critic.phi(critic_input, scaled), psi, pairwise=False)[0].numpy()

        policy, stop = logits(np.stack(actions)), logits(np.zeros_like(np.stack(actions)))
    metrics = {
        "at_goal": len(states) / len(episodes),
        "logit_policy": float(policy.mean()),
        "logit_stop": float(stop.mean()),
        "policy_over_stop": float(np.mean(policy > stop)),
    }
    if obs[goal_key].shape[1] == obs["observation"].shape[1]:
        slots, target = obs[goal_key][:, gripper], obs[goal_key][:, success_slot][:, : obj.stop - obj.start]
        metrics["gripper_slot_to_target"] = float(np.linalg.norm(slots - target, axis=1).mean())
        metrics["gripper_to_gripper_slot"] = float(np.linalg.norm(obs["observation"][:, gripper] - slots, axis=1).mean())
    return metrics


def critic_metrics(model: ContrastiveRL, n_batches: int, transitions_per_episode: int = 1) -> dict[str, float]:
    """
    :param model: A ContrastiveRL model whose replay buffer holds the episodes to score
    :param n_batches: Batches of ``model.batch_size`` to average over
    :param transitions_per_episode: Transitions of each drawn episode per batch (the buffer's ``sample`` option)
    :return: ``logit_separation`` of the first critic's logits, averaged over batches drawn as training draws
        them, with ``logit_gap`` (mean positive minus mean negative logit), ``chance_categorical`` and
        ``episode_chance_categorical``
    """
    assert model.replay_buffer is not None
    model.policy.set_training_mode(False)
    scores = []
    with th.no_grad():
        for _ in range(n_batches):
            data = model.replay_buffer.sample(  # type: ignore[call-arg]
                model.batch_size, env=model._vec_normalize_env, transitions_per_episode=transitions_per_episode
            )
            critic_input = model.policy.critic_input(model.policy.state(data.observations), data.goals.roll(1, dims=0))
            logits = model.critic(critic_input, data.actions, {model.policy.goal_key: data.goals})[:1]
            scores.append(logit_separation(logits))
    mean = {key: float(np.mean([score[key] for score in scores])) for key in scores[0]}
    # A critic that only told episodes apart would rank its own future goal first among the rows of its episode in the
    # batch, at random: its accuracy is the expected number of distinct episodes in a batch, over the batch size. A
    # batch draws its episodes in proportion to their transitions, once per row or once per group of rows.
    rows, columns = episode_starts(model.replay_buffer)
    shares = model.replay_buffer.episode_length[rows, columns] / model.replay_buffer.n_transitions
    draws = -(-model.batch_size // transitions_per_episode)
    episode_chance = float(np.sum(1 - (1 - shares) ** draws) / model.batch_size)
    return {
        **mean,
        "logit_gap": mean["logits_pos"] - mean["logits_neg"],
        "chance_categorical": 1 / model.batch_size,
        "episode_chance_categorical": episode_chance,
    }


def episode_starts(buffer: EpisodicGoalBuffer) -> tuple[np.ndarray, np.ndarray]:
    """:return: The rows and the env columns of the first states of the buffer's finished episodes"""
    return np.nonzero((buffer.episode_length > 0) & (buffer.episode_start == np.arange(buffer.buffer_size)[:, None]))


def buffer_episodes(policy: BasePolicy, buffer: EpisodicGoalBuffer, n_episodes: int, seed: int) -> list[Episode]:
    """
    :param policy: The policy whose action space the buffer's actions are scaled from
    :param buffer: A replay buffer
    :param n_episodes: Episodes to take (at most all its finished ones)
    :param seed: Seed of the draw
    :return: That many of the buffer's finished episodes, drawn at random, their actions in the env's units
    """
    rows, columns = episode_starts(buffer)
    picked = np.random.default_rng(seed).choice(len(rows), size=min(n_episodes, len(rows)), replace=False)
    episodes = []
    for start, column in zip(rows[picked], columns[picked], strict=True):
        episode_rows = (start + np.arange(buffer.episode_length[start, column] + 1)) % buffer.buffer_size
        observations = {key: buffer.get_observations(key, episode_rows, column) for key in buffer.observation_space.spaces}
        actions = policy.unscale_action(buffer.actions[episode_rows[:-1], column])
        episodes.append(Episode(observations, actions))
    return episodes


def diagnose(
    run: Path,
    model_path: Path | None = None,
    n_episodes: int = 50,
    seed: int = 10_000,
    layout: tuple[slice, slice] | None = None,
    reach_radius: float = 0.05,
    n_batches: int = 20,
    group: int = 16,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """
    :param run: A ``train_eval`` run folder
    :param model_path: The zip to diagnose (default: ``run/model.zip``)
    :param n_episodes: Held-out deterministic episodes
    :param seed: Seed of the first episode's reset (episode ``i`` resets with ``seed + i``)
    :param layout: The gripper's and the object's slots in ``observation`` (default: ``LAYOUTS`` by env id;
        None there: no object metrics)
    :param reach_radius: Gripper-to-object distance (m) that counts as reaching the object
    :param n_batches: Batches per critic score
    :param group: Transitions of each episode in the grouped batches' scores
    :param overrides: Settings replacing the run's own in the held-out episodes (``train_eval``'s ``--set``), e.g. another
        ``env_wrapper`` to act under another commanded goal
    :return: The diagnosis (also what ``main`` writes)
    """
    args = make_parser().parse_args(recorded_argv(run))
    settings = {**parse_overrides(args.set), **(overrides or {})}
    _, hyperparams, env_settings = run_settings(args.env, args.algo, settings, recorded_entry(run))
    env_settings = {**env_settings, "n_envs": 1, "vec_env_class": "dummy"}
    _, eval_env = make_envs(args.env, gamma=hyperparams.get("gamma", 0.99), seed=seed, **{"normalize": False, **env_settings})
    normalizer = None
    if (run / "vecnormalize.pkl").exists():
        normalizer = VecNormalize.load(
            str(run / "vecnormalize.pkl"), eval_env.venv if isinstance(eval_env, VecNormalize) else eval_env
        )
        normalizer.training, normalizer.norm_reward = False, False
        eval_env = normalizer
    model_path = model_path or run / "model.zip"
    algorithm_class: type[BaseAlgorithm] = ALGORITHMS[args.algo][0]
    model = algorithm_class.load(model_path, env=eval_env, device="cpu")

    def act(obs: dict[str, np.ndarray]) -> np.ndarray:
        batch = {key: value[None] for key, value in obs.items()}
        return model.predict(normalizer.normalize_obs(batch) if normalizer else batch, deterministic=True)[0][0]

    env = _first_env(eval_env)
    episodes = collect_episodes(env, n_episodes, act, seed=seed, info_keys=(SUCCESS_KEY,))
    successes = [np.asarray(episode.infos[SUCCESS_KEY], dtype=bool) for episode in episodes]  # type: ignore[index]
    diagnosis: dict[str, Any] = {
        "run": str(run),
        "model": str(model_path),
        "env": args.env,
        "algo": args.algo,
        "steps": model.num_timesteps,
        "episodes": n_episodes,
        "seed": seed,
        "overrides": overrides or {},
        "success_any": float(np.mean([s.any() for s in successes])),
        "success_final": float(np.mean([s[-1] for s in successes])),
        "time_at_goal": float(np.mean([s.mean() for s in successes])),
    }
    layout = layout or next((slots for prefix, slots in LAYOUTS.items() if args.env.startswith(prefix)), None)
    if layout is not None:
        try:
            success_slot = env.get_wrapper_attr("success_slot")
        except AttributeError:
            success_slot = slice(None)
        per_episode = [object_metrics(episode, *layout, success_slot, reach_radius) for episode in episodes]
        diagnosis["object"] = {key: float(np.mean([m[key] for m in per_episode])) for key in per_episode[0]}
    if isinstance(model, ContrastiveRL) and layout is not None:
        diagnosis["at_goal"] = at_goal_metrics(model, episodes, *layout, success_slot, normalizer)
    if isinstance(model, ContrastiveRL):
        model.buffer_size = sum(len(episode.actions) + 1 for episode in episodes)
        model.load_dataset(episodes)
        diagnosis["critic"] = {"held_out": critic_metrics(model, n_batches), "batch_size": model.batch_size}
        grouped = {"transitions_per_episode": group, "held_out": critic_metrics(model, n_batches, group)}
        diagnosis["critic"]["grouped"] = grouped
        checkpoint = latest_checkpoint(run / "checkpoints")
        if checkpoint is not None and (checkpoint / "replay_buffer.pkl").exists():
            # The training envs' buffer, scored as it is: load_replay_buffer would refuse its env count.
            training_buffer = load_from_pkl(checkpoint / "replay_buffer.pkl")
            model.replay_buffer = training_buffer
            diagnosis["critic"]["training_buffer"] = critic_metrics(model, n_batches)
            diagnosis["critic"]["training_buffer_checkpoint"] = str(checkpoint)
            # As many of its episodes as were held out, in a buffer of the held-out one's size.
            training_episodes = buffer_episodes(model.policy, training_buffer, n_episodes, seed)
            model.buffer_size = sum(len(episode.actions) + 1 for episode in training_episodes)
            model.replay_buffer = None
            model.load_dataset(training_episodes)
            diagnosis["critic"]["training_episodes"] = critic_metrics(model, n_batches)
            grouped["training_episodes"] = critic_metrics(model, n_batches, group)
    return diagnosis


def _first_env(vec_env: VecEnv) -> Any:
    """:return: the (wrapped) gymnasium env under a one-env ``DummyVecEnv``, through ``VecNormalize``"""
    while not isinstance(vec_env, DummyVecEnv):
        vec_env = vec_env.venv  # type: ignore[attr-defined]
    return vec_env.envs[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", type=Path, required=True, help="a train_eval run folder")
    parser.add_argument("--model", type=Path, default=None, help="the zip (default: RUN/model.zip)")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=10_000)
    parser.add_argument("--gripper", type=parse_slice, default=None, help="slot of the gripper's xyz, e.g. 0:3")
    parser.add_argument("--object", type=parse_slice, default=None, help="slot of the object's xyz, e.g. 3:6")
    parser.add_argument("--reach-radius", type=float, default=0.05)
    parser.add_argument("--batches", type=int, default=20, help="batches per critic score")
    parser.add_argument("--group", type=int, default=16, help="transitions per episode in the grouped batches")
    parser.add_argument(
        "--set", nargs="*", default=[], metavar="KEY=VALUE", help="settings replacing the run's in the held-out episodes"
    )
    parser.add_argument("--out", type=Path, default=None, help="default: RUN/diagnosis.json")
    args = parser.parse_args()
    if (args.gripper is None) != (args.object is None):
        parser.error("give both --gripper and --object, or neither")
    if args.group < 1:
        parser.error(f"--group {args.group} is not a number of transitions per episode: give 1 or more, e.g. 16")
    model = args.model or args.run / "model.zip"
    if not model.is_file():
        parser.error(f"no model at {model}: give --model the zip of a saved model, or --run a folder holding model.zip")
    layout = None if args.gripper is None else (args.gripper, args.object)
    diagnosis = diagnose(
        args.run,
        model,
        args.episodes,
        args.seed,
        layout,
        args.reach_radius,
        args.batches,
        args.group,
        parse_overrides(args.set),
    )
    out = args.out or args.run / "diagnosis.json"
    out.write_text(json.dumps(diagnosis, indent=2))
    print(json.dumps(diagnosis, indent=2))


if __name__ == "__main__":
    main()
