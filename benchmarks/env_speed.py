"""
Steps per second of every registered env (state, and image with rendering) and of the Fetch tasks, and
bytes per stored transition of image envs: ContrastiveRL's buffer against SB3's HerReplayBuffer.
Also draws every image task's first observation and goal image (``image_tasks.png`` next to ``--out``).

    MUJOCO_GL=egl python -m benchmarks.env_speed [--steps 5000] [--out benchmarks/results/env_speed.json]
"""

import argparse
import json
from pathlib import Path

import gymnasium as gym
import gymnasium_robotics
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from stable_baselines3 import SAC, HerReplayBuffer

from benchmarks.speed import buffer_nbytes, steps_per_second
from sb3_contrastive import ContrastiveRL
from sb3_contrastive.envs import ENVS

gym.register_envs(gymnasium_robotics)
FETCH = ["FetchReach-v4", "FetchPush-v4"]


def image_bytes_per_transition(env_id: str, capacity: int = 10_000) -> dict[str, float]:
    """:return: bytes per stored transition of both buffers, at equal capacity"""
    episode = gym.make(env_id).spec.max_episode_steps
    crl = ContrastiveRL("MultiInputPolicy", gym.make(env_id), buffer_size=capacity, device="cpu")
    her = SAC("MultiInputPolicy", gym.make(env_id), buffer_size=capacity, replay_buffer_class=HerReplayBuffer, device="cpu")
    crl_bytes = buffer_nbytes(crl.replay_buffer) / (capacity * episode / (episode + 1))  # T + 1 rows per T transitions
    her_bytes = buffer_nbytes(her.replay_buffer) / capacity
    return {"ContrastiveRL": crl_bytes, "SAC+HER": her_bytes, "ratio": crl_bytes / her_bytes}


def draw_image_tasks(env_ids: list[str], path: Path, seed: int = 1) -> None:
    """Save each image task's observation (top row) and goal image (bottom row) after ``reset(seed=seed)``."""
    fig, axes = plt.subplots(2, len(env_ids), figsize=(1.8 * len(env_ids), 4), squeeze=False)
    for column, env_id in enumerate(env_ids):
        env = gym.make(env_id)
        obs, _ = env.reset(seed=seed)
        env.close()
        axes[0, column].imshow(obs["observation"])
        axes[1, column].imshow(obs["desired_goal"])
        axes[0, column].set_title(env_id.split("/")[-1], fontsize=6)
    for ax in axes.flat:
        ax.set(xticks=[], yticks=[])
    axes[0, 0].set_ylabel("observation")
    axes[1, 0].set_ylabel("goal image")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5_000)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/env_speed.json"))
    args = parser.parse_args()
    results = {
        "steps_per_second": {env_id: round(steps_per_second(env_id, args.steps)) for env_id in [*ENVS, *FETCH]},
        "image_bytes_per_transition": {env_id: image_bytes_per_transition(env_id) for env_id in ENVS if "Image" in env_id},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))
    draw_image_tasks([env_id for env_id in ENVS if "Image" in env_id], args.out.parent / "image_tasks.png")
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
