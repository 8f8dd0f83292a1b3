"""
Replay-buffer memory, on the real envs:

- bytes per stored transition at capacity of ContrastiveRL's buffer (its lean layout, and the plain layout
  without its savings: every key at every row, in the env's dtype) and of SB3's ``HerReplayBuffer``, on the Fetch state
  tasks and every registered image task;
- ``sample(256)`` calls/s of both layouts on the same data, in alternating rounds;
- the peak RSS of a process that fills a 1,000,000-transition buffer of 64x64x3 images (FetchPushImage frames).

    MUJOCO_GL=egl python -m benchmarks.memory [--state-capacity 20000] [--image-capacity 3000]
        [--rss-transitions 1000000] [--out benchmarks/results/memory.json]
"""

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import gymnasium_robotics
import numpy as np
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env

from benchmarks.speed import buffer_nbytes, timed
from sb3_contrastive import EpisodicGoalBuffer
from sb3_contrastive.envs import ENVS

gym.register_envs(gymnasium_robotics)
STATE_TASKS = ["FetchReach-v4", "FetchPush-v4"]
IMAGE_TASKS = [env_id for env_id in ENVS if env_id.endswith("Image-v0")]
# The buffer without the lean layout's savings: every key at every row, in the env's dtype.
PLAIN_LAYOUT = dict(float_dtype=None, achieved_goal_source=None, goal_per_episode=False)


def fill(env_id: str, buffers: list[EpisodicGoalBuffer], seed: int = 0) -> None:
    """Step ``env_id`` with random actions and add every step to every buffer, until the first is full."""
    env = gym.make(env_id)
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    while not buffers[0].column_full.all():
        action = env.action_space.sample()
        next_obs, _, terminated, truncated, _ = env.step(action)
        done = np.array([terminated or truncated])
        batch = {key: value[None] for key, value in obs.items()}
        next_batch = {key: value[None] for key, value in next_obs.items()}
        for buffer in buffers:
            buffer.add(batch, next_batch, action[None], np.zeros(1), done, [{}])
        obs = env.reset()[0] if done[0] else next_obs
    env.close()


def buffers_at_capacity(env_id: str, capacity: int) -> dict[str, Any]:
    """:return: both layouts filled to ``capacity`` rows, and an allocated ``HerReplayBuffer`` of that capacity"""
    env = gym.make(env_id)
    lean, plain = (
        EpisodicGoalBuffer(capacity, env.observation_space, env.action_space, device="cpu", **kwargs)  # type: ignore[arg-type]
        for kwargs in ({}, PLAIN_LAYOUT)
    )
    fill(env_id, [lean, plain])
    # HerReplayBuffer allocates every array up front: its bytes at capacity are those at creation.
    her = HerReplayBuffer(capacity, env.observation_space, env.action_space, make_vec_env(env_id), device="cpu")
    return {"lean": lean, "plain": plain, "her": her, "episode_steps": env.spec.max_episode_steps}  # type: ignore[union-attr]


def bytes_per_transition(buffers: dict[str, Any]) -> dict[str, float]:
    """:return: bytes per stored transition of each buffer (an episode of T transitions takes T + 1 rows of ours)"""
    steps = buffers["episode_steps"]
    ours = buffers["lean"].buffer_size * steps / (steps + 1)
    result = {
        "ContrastiveRL (lean)": buffers["lean"].nbytes / ours,
        "ContrastiveRL (plain)": buffers["plain"].nbytes / ours,
        "SAC+HER": buffer_nbytes(buffers["her"]) / buffers["her"].buffer_size,
    }
    result["ratio lean / HER"] = result["ContrastiveRL (lean)"] / result["SAC+HER"]
    result["ratio plain / HER"] = result["ContrastiveRL (plain)"] / result["SAC+HER"]
    return result


def sample_speed(lean: EpisodicGoalBuffer, plain: EpisodicGoalBuffer, rounds: int = 15, calls: int = 300) -> dict[str, float]:
    """:return: ``sample(256)`` calls/s of both layouts (median of alternating rounds) and their ratio"""
    speeds: dict[str, list[float]] = {"lean": [], "plain": []}
    for _ in range(rounds):
        for name, buffer in (("lean", lean), ("plain", plain)):
            speeds[name].append(timed(lambda buffer=buffer: buffer.sample(256), calls))
    result = {f"{name} sample(256) calls/s": float(np.median(values)) for name, values in speeds.items()}
    result["ratio lean / plain"] = result["lean sample(256) calls/s"] / result["plain sample(256) calls/s"]
    return result


def peak_rss_bytes() -> int:
    """:return: this process's peak resident memory (``VmHWM``: unlike ``ru_maxrss``, not inherited across exec)"""
    line = next(line for line in Path("/proc/self/status").read_text().splitlines() if line.startswith("VmHWM:"))
    return int(line.split()[1]) * 1024


def fill_image_buffer(frames_path: Path, n_transitions: int, episode_steps: int = 50) -> dict[str, float]:
    """
    In this process: fill an ``n_transitions`` buffer (one env, lean layout) with the recorded frames, cycled in
    ``episode_steps``-step episodes, each with its recorded goal image.

    :return: peak RSS before the buffer and after it is full (bytes), the buffer's ``nbytes`` and the seconds taken
    """
    recorded = np.load(frames_path)
    frames, goals = recorded["frames"], recorded["goals"]
    image = gym.spaces.Box(0, 255, shape=frames.shape[1:], dtype=np.uint8)
    space = gym.spaces.Dict({"observation": image, "achieved_goal": image, "desired_goal": image})
    actions = gym.spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
    before = peak_rss_bytes()
    start = time.perf_counter()
    buffer = EpisodicGoalBuffer(n_transitions, space, actions, device="cpu")
    action = np.zeros((1, 4), dtype=np.float32)
    step = 0
    while not buffer.column_full.all():
        index = step % len(frames)
        goal = goals[(step // episode_steps) % len(goals)][None]
        obs = {"observation": frames[index][None], "achieved_goal": frames[index][None], "desired_goal": goal}
        done = np.array([step % episode_steps == episode_steps - 1])
        buffer.add(obs, obs, action, np.zeros(1), done, [{}])
        step += 1
    return {
        "peak_rss_before_buffer_bytes": before,
        "peak_rss_bytes": peak_rss_bytes(),
        "buffer_nbytes": buffer.nbytes,
        "goal_pool_slots": len(buffer.goal_pool),
        "seconds": time.perf_counter() - start,
    }


def image_buffer_peak_rss(n_transitions: int, env_id: str = "sb3_contrastive/FetchPushImage-v0") -> dict[str, float]:
    """:return: ``fill_image_buffer``'s figures, measured in a fresh process on frames of ``env_id``"""
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    frames, goals = [], []
    for _ in range(3):  # three real episodes
        goals.append(obs["desired_goal"])
        for _ in range(env.spec.max_episode_steps):  # type: ignore[union-attr]
            frames.append(obs["observation"])
            obs, *_ = env.step(env.action_space.sample())
        obs, _ = env.reset()
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "frames.npz"
        np.savez(path, frames=np.array(frames), goals=np.array(goals))
        code = (
            "import json; from benchmarks.memory import fill_image_buffer; "
            f"print(json.dumps(fill_image_buffer({str(path)!r}, {n_transitions})))"
        )
        output = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    return {"env_id": env_id, "transitions": n_transitions, **json.loads(output.strip().splitlines()[-1])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--state-capacity", type=int, default=20_000, help="rows of each state-task buffer")
    parser.add_argument("--image-capacity", type=int, default=3_000, help="rows of each image-task buffer")
    parser.add_argument("--rss-transitions", type=int, default=1_000_000, help="0 skips the peak-RSS measurement")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/memory.json"))
    args = parser.parse_args()

    results: dict[str, Any] = {"bytes_per_transition": {}, "sampling": {}}
    for env_id in [*STATE_TASKS, *IMAGE_TASKS]:
        buffers = buffers_at_capacity(env_id, args.state_capacity if env_id in STATE_TASKS else args.image_capacity)
        results["bytes_per_transition"][env_id] = bytes_per_transition(buffers)
        results["sampling"][env_id] = sample_speed(buffers["lean"], buffers["plain"])
        print(env_id, results["bytes_per_transition"][env_id], results["sampling"][env_id], flush=True)
    if args.rss_transitions:
        results["image_buffer_peak_rss"] = image_buffer_peak_rss(args.rss_transitions)
        print(results["image_buffer_peak_rss"])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
