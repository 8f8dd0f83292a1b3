"""A training process killed with SIGKILL resumes from its last checkpoint and loses nothing."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.save_util import load_from_pkl

from benchmarks.hyperparams import yaml_entry
from sb3_contrastive.common.checkpoints import latest_checkpoint

ROOT = Path(__file__).resolve().parents[1]
STEPS, CHECKPOINT_FREQ, EPISODE = 4_000, 1_000, 50  # PointReach episodes: 50 steps
COMMAND = [
    sys.executable, "-m", "benchmarks.train_eval", "--env", "sb3_contrastive/PointReach-v0", "--steps", str(STEPS),
    "--eval-freq", "500", "--eval-episodes", "3", "--checkpoint-freq", str(CHECKPOINT_FREQ),
    "--set", "n_envs=3", "learning_starts=300", "buffer_size=60000", "batch_size=32", "gradient_steps=4",
]  # fmt: skip


def finished_episodes(buffer, env_idx: int) -> list[tuple[int, int]]:
    """:return: (first row, transitions) of every finished episode of one column, in row order"""
    rows = np.flatnonzero(buffer.episode_length[: buffer.column_pos[env_idx], env_idx] > 0)
    starts = sorted({int(buffer.episode_start[row, env_idx]) for row in rows})
    return [(start, int(buffer.episode_length[start, env_idx])) for start in starts]


@pytest.mark.slow
def test_killed_run_resumes_from_its_checkpoint(tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    process = subprocess.Popen(
        [*COMMAND, "--out", str(out)], cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.time() + 300
    while latest_checkpoint(out / "checkpoints") is None and process.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    process.send_signal(signal.SIGKILL)  # mid-training, perhaps mid-episode or mid-save
    process.wait()
    checkpoint = latest_checkpoint(out / "checkpoints")
    assert checkpoint is not None
    # The killed run's summary and curve are those of its last evaluation, marked as a run that has not ended.
    killed = json.loads((out / "summary.json").read_text())
    assert not killed["complete"] and killed["evaluated"] == "last evaluation" and (out / "curve.png").exists()
    assert killed["curve_timesteps"] and killed["steps"] >= killed["curve_timesteps"][-1]
    for key in ("success_any", "success_final", "time_at_goal"):
        assert killed[key] == killed[f"curve_{key}"][-1], key
    before = load_from_pkl(checkpoint / "replay_buffer.pkl")
    state = json.loads((checkpoint / "state.json").read_text())
    assert state["num_timesteps"] >= CHECKPOINT_FREQ and state["evaluations"]["timesteps"]

    def resume(*session: str) -> dict:
        command = [sys.executable, "-m", "benchmarks.train_eval", "--resume", str(out), *session]
        result = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True)
        assert result.returncode == 0, result.stderr[-3000:]
        assert "Resuming" in result.stdout
        return json.loads((out / "summary.json").read_text())

    # The run records the yaml entry it started with, and goes on with it whatever the file says then.
    recorded = json.loads((out / "run.json").read_text())
    assert recorded["entry"] == yaml_entry("sb3_contrastive/PointReach-v0")
    # A working period that ends before the budget, checkpointed where it stopped, then one that finishes.
    first = resume("--session-minutes", "0.02")
    assert json.loads((out / "run.json").read_text()) == recorded, "a resume keeps the command and the entry"
    assert state["num_timesteps"] < first["steps"] < STEPS and not first["complete"], "only the working period ended"
    assert int(latest_checkpoint(out / "checkpoints").name.split("_")[1]) == first["steps"]
    summary = resume()
    assert summary["complete"]
    assert [p["from_step"] for p in summary["periods"]] == [0, state["num_timesteps"], first["steps"]]
    assert summary["periods"][-1]["to_step"] == summary["steps"] and "cores" in summary["periods"][0]["machine"]
    # Collection goes in rollouts of train_freq (16) steps of each of the 3 envs.
    assert STEPS <= summary["steps"] < STEPS + 16 * 3, "the step count went on from the checkpoint to the budget"
    timesteps = summary["curve_timesteps"]
    assert timesteps[: len(state["evaluations"]["timesteps"])] == state["evaluations"]["timesteps"], "the curve goes on"
    assert timesteps == sorted(timesteps) and timesteps[-1] > state["num_timesteps"]
    assert len(summary["curve_train_seconds"]) == len(summary["curve_time_at_goal"]) == len(timesteps)
    # Every evaluation, before and after each resume, on one grid: every 166 steps of the 3 envs.
    assert all(t % (500 // 3 * 3) == 0 for t in timesteps), timesteps

    # A finished run goes on to a new budget, its command otherwise the same.
    longer = resume("--steps", str(STEPS + CHECKPOINT_FREQ))
    assert longer["complete"] and STEPS + CHECKPOINT_FREQ <= longer["steps"] < STEPS + CHECKPOINT_FREQ + 16 * 3
    assert longer["curve_timesteps"][: len(timesteps)] == timesteps and longer["curve_timesteps"][-1] > timesteps[-1]
    argv = json.loads((out / "run.json").read_text())["argv"]
    assert argv.count("--steps") == 1 and argv[argv.index("--steps") + 1] == str(STEPS + CHECKPOINT_FREQ)
    assert [a for a in argv if a != "--steps" and a != str(STEPS + CHECKPOINT_FREQ)] == [
        a for a in recorded["argv"] if a != "--steps" and a != str(STEPS)
    ], "the rest of the command is the recorded one"
    # The envs of a resumed run are built from its recorded entry, not from the file.
    recorded = json.loads((out / "run.json").read_text())
    (out / "run.json").write_text(json.dumps({**recorded, "entry": {**recorded["entry"], "env_wrapper": "nope.Nope"}}))
    result = subprocess.run(
        [sys.executable, "-m", "benchmarks.train_eval", "--resume", str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
    )
    assert result.returncode != 0 and "env_wrapper 'nope.Nope' is not an importable" in result.stderr

    after = load_from_pkl(latest_checkpoint(out / "checkpoints") / "replay_buffer.pkl")
    for env_idx in range(3):
        kept = finished_episodes(before, env_idx)
        end = int(before.column_pos[env_idx])
        # The finished episodes of the checkpoint are there, state for state.
        assert finished_episodes(after, env_idx)[: len(kept)] == kept
        for key in before.observation_space.spaces:
            np.testing.assert_array_equal(
                after.get_observations(key, slice(end), env_idx), before.get_observations(key, slice(end), env_idx)
            )
        # The episode the kill interrupted ends at its last stored state; the next one starts on its own row.
        unfinished = int(before.current_states[env_idx])
        if unfinished >= 2:
            assert finished_episodes(after, env_idx)[len(kept)] == (end - unfinished, unfinished - 1)
        assert int(after.episode_start[end, env_idx]) == end, "no episode is glued across the kill"
        assert all(0 < length <= EPISODE for _, length in finished_episodes(after, env_idx))
