"""
The paper's representation analyses on point NineRooms (state): linear probe (F.1), t-SNE (F.6) and the critic's
gradient similarity (Fig. 17).

    python -m benchmarks.analysis [--env sb3_contrastive/PointNineRooms-v0] [--steps 20000] [--seeds 0 1] [--out DIR]
    python -m benchmarks.analysis --report                # only aggregate the seeds that have run

Trains ContrastiveRL (the shipped config) and SAC + HER (rl-zoo style: 4 future goals per transition)
for the same steps, then regresses the shortest-path distance (in cells) between a state and a goal
from frozen critic features of each, and of an untrained ContrastiveRL, on 2,000 random (state, goal)
pairs. Fig. 17: the cosine similarities of the critic's gradients at one state and 32 goals (and at one goal and 32
states), untrained and trained. Each seed writes ``probe.png``, ``tsne.png``, ``gradients.png`` and ``analysis.json``
into ``<out>/seed_<seed>``; ``<out>/table.md`` holds every seed's numbers and their mean. ``--env
sb3_contrastive/PointNineRoomsImage-v0`` runs the paper's image version (CNN towers; much slower on CPU).
"""

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from stable_baselines3 import SAC, HerReplayBuffer

from benchmarks.hyperparams import load_hyperparams
from sb3_contrastive import ContrastiveRL
from sb3_contrastive.crl.analysis import critic_features, gradient_similarity, linear_probe, tsne_embedding
from sb3_contrastive.envs import PointMazeEnv


def maze_observations(env: PointMazeEnv, states: np.ndarray, goals: np.ndarray) -> dict[str, np.ndarray]:
    """:return: the env's observations of the given positions (images in the image version)"""
    states_obs, goals_obs = (np.stack([env._as_goal(p) for p in positions]) for positions in (states, goals))
    return {"observation": states_obs, "achieved_goal": states_obs, "desired_goal": goals_obs}


def probe_data(env: PointMazeEnv, n: int, seed: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """:return: observations of random (state, goal) pairs and their shortest-path distances"""
    env.reset(seed=seed)
    states = np.stack([env._sample_position() for _ in range(n)])
    goals = np.stack([env._sample_position() for _ in range(n)])
    distances = np.array([env.shortest_path_length(s, g) for s, g in zip(states, goals, strict=True)], dtype=np.float64)
    return maze_observations(env, states, goals), distances


def analyse(env_id: str, steps: int, seed: int, out: Path) -> dict:
    """
    Train, probe and draw one seed's analyses into ``out``.

    :param env_id: A point NineRooms id
    :param steps: Env steps of each trained agent
    :param seed: Seed of the agents and of the probe's pairs
    :param out: Folder of the seed's figures and ``analysis.json``
    :return: The seed's numbers, as written to ``analysis.json``
    """
    out.mkdir(parents=True, exist_ok=True)
    _, hyperparams = load_hyperparams(env_id)
    models = {"ContrastiveRL (untrained)": ContrastiveRL("MultiInputPolicy", gym.make(env_id), seed=seed, **hyperparams)}
    seconds = {}
    start = time.perf_counter()
    models["ContrastiveRL"] = ContrastiveRL("MultiInputPolicy", gym.make(env_id), seed=seed, **hyperparams).learn(
        steps, progress_bar=True
    )
    seconds["ContrastiveRL"] = time.perf_counter() - start
    start = time.perf_counter()
    her = dict(n_sampled_goal=4, goal_selection_strategy="future")
    models["SAC+HER"] = SAC(
        "MultiInputPolicy", gym.make(env_id), replay_buffer_class=HerReplayBuffer, replay_buffer_kwargs=her,
        learning_starts=hyperparams.get("learning_starts", 10_000), seed=seed, device="cpu",
    ).learn(steps, progress_bar=True)  # fmt: skip
    seconds["SAC+HER"] = time.perf_counter() - start

    env = gym.make(env_id).unwrapped
    observations, distances = probe_data(env, 2_000, seed + 1)
    probes = {name: linear_probe(critic_features(model, observations), distances, seed=seed) for name, model in models.items()}

    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.bar(list(probes), [p["r2"] for p in probes.values()], color=["#999", "#1f77b4", "#d62728"])
    ax.set(ylabel="held-out R^2", title=f"Linear probe of shortest-path distance ({steps} steps)")
    ax.tick_params(axis="x", labelsize=8)
    fig.tight_layout()
    fig.savefig(out / "probe.png", dpi=120)
    plt.close(fig)

    # t-SNE of phi(s, a = 0) over the centres of the free cells, coloured by room.
    centres = env.free_cells + 0.5
    grid = maze_observations(env, centres, centres)
    rooms = (env.free_cells[:, 0] // 4) * 3 + env.free_cells[:, 1] // 4
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.6))
    for ax, name in zip(axes, ["ContrastiveRL (untrained)", "ContrastiveRL"], strict=True):
        phi = critic_features(models[name], grid)[:, : models[name].policy.repr_dim]
        embedding = tsne_embedding(phi, perplexity=20, seed=seed)
        ax.scatter(embedding[:, 0], embedding[:, 1], c=rooms, cmap="tab10", s=14)
        ax.set(title=f"t-SNE of phi(s, 0): {name}", xticks=[], yticks=[])
    fig.tight_layout()
    fig.savefig(out / "tsne.png", dpi=120)
    plt.close(fig)

    # Fig. 17: cosine similarities of d f / d s at one state and 32 goals, and of d f / d g at one goal and 32 states.
    sample = {key: value[:32] for key, value in observations.items()}
    gradients = {
        f"{name}, d f / d {wrt}": gradient_similarity(models[name], sample, with_respect_to=wrt)
        for name in ("ContrastiveRL (untrained)", "ContrastiveRL")
        for wrt in ("state", "goal")
    }
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6))
    for ax, (name, similarity) in zip(axes, gradients.items(), strict=True):
        image = ax.imshow(similarity, vmin=-1, vmax=1, cmap="coolwarm")
        ax.set(title=name.replace(", ", "\n"), xticks=[], yticks=[])
    fig.colorbar(image, ax=axes, shrink=0.8, label="cosine similarity")
    fig.savefig(out / "gradients.png", dpi=120)
    plt.close(fig)
    off_diagonal = ~np.eye(32, dtype=bool)
    mean_similarity = {name: float(similarity[off_diagonal].mean()) for name, similarity in gradients.items()}

    results = {
        "env": env_id,
        "steps": steps,
        "seed": seed,
        "train_seconds": seconds,
        "linear_probe": probes,
        "gradient_similarity_mean_off_diagonal": mean_similarity,
    }
    (out / "analysis.json").write_text(json.dumps(results, indent=2))
    return results


def write_table(out: Path) -> str:
    """
    ``<out>/table.md``: each seed's probe R^2 and mean off-diagonal gradient similarity, and their mean over seeds.

    :param out: Folder of the ``seed_<seed>`` folders
    :return: The table
    """
    runs = [json.loads(path.read_text()) for path in sorted(out.glob("seed_*/analysis.json"))]
    if not runs:
        raise FileNotFoundError(f"No seed_*/analysis.json under {out}: run python -m benchmarks.analysis --seeds 0 1 first.")
    rows = [(f"linear probe R^2: {name}", "linear_probe", name, "r2") for name in runs[0]["linear_probe"]]
    rows += [
        (f"gradient similarity: {name}", "gradient_similarity_mean_off_diagonal", name, None)
        for name in runs[0]["gradient_similarity_mean_off_diagonal"]
    ]
    seeds = [run["seed"] for run in runs]
    lines = [
        f"{runs[0]['env']}, {runs[0]['steps']} env steps per agent; gradient similarity: the mean off-diagonal cosine "
        "similarity of the critic's gradients (Fig. 17).",
        "",
        "| measure | " + " | ".join(f"seed {seed}" for seed in seeds) + " | mean |",
        "| --- |" + " --- |" * (len(seeds) + 1),
    ]
    for label, section, name, field in rows:
        values = [run[section][name] if field is None else run[section][name][field] for run in runs]
        lines.append(f"| {label} | " + " | ".join(f"{value:.3f}" for value in values) + f" | {np.mean(values):.3f} |")
    table = "\n".join(lines) + "\n"
    (out / "table.md").write_text(table)
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="sb3_contrastive/PointNineRooms-v0", help="a point NineRooms id (state or image)")
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/analysis"))
    parser.add_argument("--report", action="store_true", help="only aggregate the seeds under --out")
    args = parser.parse_args()
    if not args.report:
        for seed in args.seeds:
            print(json.dumps(analyse(args.env, args.steps, seed, args.out / f"seed_{seed}"), indent=2))
    print(write_table(args.out))


if __name__ == "__main__":
    main()
