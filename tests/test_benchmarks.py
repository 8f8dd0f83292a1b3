"""The benchmark runner: suites that name real envs and configs, jobs in their own processes, launchers, the report."""

import json
from pathlib import Path

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest
import rl_zoo3
import torch as th
import yaml
from gymnasium.wrappers import TimeLimit
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from benchmarks.agents import AGENTS
from benchmarks.diagnose import SUCCESS_KEY, at_goal_metrics, buffer_episodes, critic_metrics, diagnose, object_metrics
from benchmarks.diagnose import main as diagnose_main
from benchmarks.hyperparams import ALGORITHMS, ENV_KEYS, evaluate_strings, load_hyperparams, make_action_noise
from benchmarks.suite import RESULTS, Job, launch, suite_jobs
from benchmarks.suite_report import MILESTONE_CURVES, final_distances, floor_curve, plot_seeds, write_report
from benchmarks.suites import SUITES, Suite, Task
from benchmarks.train_eval import make_envs, parse_overrides, run_settings, train_eval
from benchmarks.zero_action import suite_floors, zero_action_success
from sb3_contrastive import ContrastiveRL
from sb3_contrastive.common.datasets import Episode, collect_episodes
from sb3_contrastive.common.evaluation import evaluate_success
from sb3_contrastive.envs import PointReachEnv
from sb3_contrastive.envs.state_goals import FetchStateGoal
from tests.conftest import make_point_env

gym.register_envs(gymnasium_robotics)
TINY = Suite(
    tasks={"sb3_contrastive/PointReach-v0": Task(600, 300, eval_episodes=3, overrides={"learning_starts": 200})},
    agents=["contrastive_rl", "sac_her", "td3_her"],
    seeds=[0, 1],
)


@pytest.mark.parametrize("name", list(SUITES))
def test_every_suite_names_registered_envs_and_configured_agents(name):
    suite = SUITES[name]
    assert set(suite.agents) <= set(AGENTS)
    for env_id, task in suite.tasks.items():
        for agent in task.agents or suite.agents:
            algo, overrides = AGENTS[agent]
            _, hyperparams = load_hyperparams(env_id, algo)
            hyperparams = {**hyperparams, **task.overrides, **overrides}
            # Every entry builds its agent on the envs train_eval makes (a small buffer: no training here).
            env_settings = {key: hyperparams.pop(key) for key in ENV_KEYS if key in hyperparams}
            env, _ = make_envs(env_id, gamma=hyperparams.get("gamma", 0.99), seed=0, **{"normalize": False, **env_settings})
            hyperparams = make_action_noise(hyperparams, env.action_space.shape[0])
            model = ALGORITHMS[algo][0]("MultiInputPolicy", env, **{**hyperparams, "buffer_size": 1_000}, device="cpu")
            # Learning starts once every env has ended an episode (HerReplayBuffer cannot sample before).
            episode_steps = gym.spec(env_id).max_episode_steps
            assert model.learning_starts >= env.num_envs * episode_steps, (env_id, agent, model.learning_starts)


def wrappers_listed(env_settings: dict) -> dict:
    """rl-zoo's ``env_wrapper`` as a list (a --set gives one wrapper's dict, a yaml entry a list of them)."""
    wrapper = env_settings.get("env_wrapper")
    return {**env_settings, "env_wrapper": wrapper if isinstance(wrapper, list) else [wrapper]}


@pytest.mark.parametrize(
    "suite, agent",
    [
        ("push_hold", "contrastive_rl_hold_goal"),
        ("push_hold", "contrastive_rl_hold_goal_layer_norm"),
        ("her_baselines", "contrastive_rl"),  # the entry as it ships: push_hold's hold + layer norm runs
        ("her_baselines", "contrastive_rl_paper_goal"),  # the entry before hold and layer norm
    ],
)
def test_the_fetch_push_agents_rebuild_the_runs_they_measured(suite, agent):
    # The agents are changes from the shipped entry, which has since taken hold and layer norm: run anew, each must
    # still train what its committed runs trained (their run.json: the entry they started from and their --set).
    runs = sorted((RESULTS / suite / "FetchPush-v4" / agent).glob("seed_*/run.json"))
    assert runs
    algo, overrides = AGENTS[agent]
    _, kwargs, env_settings = run_settings("FetchPush-v4", algo, overrides)
    env, _ = make_envs("FetchPush-v4", normalize=False, gamma=0.99, seed=0, **env_settings)
    policy = repr(ContrastiveRL("MultiInputPolicy", env, **{**kwargs, "buffer_size": 1_000}, device="cpu").policy)
    for path in runs:
        run = json.loads(path.read_text())
        recorded = run_settings(
            "FetchPush-v4", algo, parse_overrides(run["argv"][run["argv"].index("--set") + 1 :]), run["entry"]
        )
        assert wrappers_listed(recorded[2]) == wrappers_listed(env_settings), path
        assert {**recorded[1], "policy_kwargs": None} == {**kwargs, "policy_kwargs": None}, path
        model = ContrastiveRL("MultiInputPolicy", env, **{**recorded[1], "buffer_size": 1_000}, device="cpu")
        assert repr(model.policy) == policy, path  # the towers' layers, layer norms included


def test_make_envs_passes_env_kwargs_to_every_env():
    env, eval_env = make_envs(
        "sb3_contrastive/SawyerPushStateGoal-v0", normalize=False, gamma=0.99, seed=0, n_envs=2, env_kwargs={"hold": True}
    )
    assert all(e.unwrapped.hold for e in [*env.envs, *eval_env.envs])
    plain, _ = make_envs("sb3_contrastive/SawyerPushStateGoal-v0", normalize=False, gamma=0.99, seed=0)
    assert not plain.envs[0].unwrapped.hold
    with pytest.raises(ValueError, match="Unknown goal 'nope'"):
        make_envs("sb3_contrastive/SawyerPush-v0", normalize=False, gamma=0.99, seed=0, env_kwargs={"goal": "nope"})


def test_baselines_use_her_with_future_goals_and_td3_gets_gaussian_noise():
    _, sac = load_hyperparams("FetchReach-v4", "sac_her")
    assert sac["replay_buffer_class"].__name__ == "HerReplayBuffer"
    assert sac["replay_buffer_kwargs"] == {"goal_selection_strategy": "future", "n_sampled_goal": 4}
    _, td3 = load_hyperparams("FetchReach-v4", "td3_her")
    noise = make_action_noise(td3, 4)["action_noise"]
    np.testing.assert_allclose(noise._sigma, 0.1)
    assert "action_noise" not in make_action_noise(sac, 4)
    with pytest.raises(KeyError, match="has no entry for"):
        load_hyperparams("CartPole-v1", "sac_her")


@pytest.mark.slow
def test_local_launcher_runs_each_job_in_its_own_folder_once_and_reports(tmp_path):
    jobs = suite_jobs(TINY, tmp_path)
    assert len(jobs) == 6 and len({job.out for job in jobs}) == 6
    launch(jobs, "local", workers=2)
    for job in jobs:
        summary = json.loads((job.out / "summary.json").read_text())
        # The env steps taken: SB3 collects whole rollouts (ContrastiveRL's train_freq is 16 steps).
        assert summary["algo"] == AGENTS[job.agent][0] and summary["seed"] == job.seed and 600 <= summary["steps"] < 616
        assert len(summary["curve_success_any"]) == 2 and "--algo" in summary["command"] and "cores" in summary["machine"]
        assert (job.out / "progress.csv").stat().st_size > 0 and list(job.out.glob("events.out.tfevents.*"))
    stamps = [(job.out / "summary.json").stat().st_mtime for job in jobs]
    launch(jobs, "local", workers=2)  # finished jobs are not run again
    assert stamps == [(job.out / "summary.json").stat().st_mtime for job in jobs]

    table = write_report(TINY, tmp_path)
    rows = [line for line in table.splitlines() if line.startswith("| sb3_contrastive/PointReach-v0")]
    assert [row.split("|")[2].strip() for row in rows] == TINY.agents and all(row.split("|")[3].strip() == "2" for row in rows)
    assert (tmp_path / "table.md").read_text() == table and (tmp_path / "curves_sb3_contrastive_PointReach-v0.png").exists()


@pytest.mark.slow
def test_a_job_stopped_by_its_working_period_goes_on_at_the_next_launch(tmp_path):
    task = Task(2_000, 500, eval_episodes=3, overrides={"learning_starts": 200, "gradient_steps": 4}, checkpoint_freq=500)
    suite = Suite({"sb3_contrastive/PointReach-v0": task}, ["contrastive_rl"], [0])
    [job] = suite_jobs(suite, tmp_path, session_minutes=0.01)
    launch([job], "local", workers=1)
    first = json.loads((job.out / "summary.json").read_text())
    assert first["steps"] < task.steps and not first["complete"] and not job.complete()
    assert "| contrastive_rl | 1 (1 in progress) |" in write_report(suite, tmp_path)
    [job] = suite_jobs(suite, tmp_path)
    assert job.command()[3:5] == ["--resume", str(job.out)]
    launch([job], "local", workers=1)
    summary = json.loads((job.out / "summary.json").read_text())
    # PointReach's entry collects in rollouts of 16 steps.
    assert summary["complete"] and task.steps <= summary["steps"] < task.steps + 16
    assert "| contrastive_rl | 1 |" in write_report(suite, tmp_path)
    assert [period["from_step"] for period in summary["periods"]] == [0, first["steps"]]
    assert summary["curve_timesteps"][: len(first["curve_timesteps"])] == first["curve_timesteps"]
    log = (job.out / "stdout.log").read_text()
    assert "Wall-clock budget" in log and f"Resuming {job.out}" in log, "one log, both launches"
    stamp = (job.out / "summary.json").stat().st_mtime
    launch([job], "local", workers=1)  # an ended run is not run again
    assert (job.out / "summary.json").stat().st_mtime == stamp


def test_report_pairs_each_seed_with_its_zero_action_floor(tmp_path):
    suite = Suite({"FetchPush-v4": Task(60, 10)}, ["contrastive_rl", "sac_her"], [0, 1])
    curves = {("contrastive_rl", 0): [0.1, 0.2, 0.3], ("contrastive_rl", 1): [0.0, 0.4, 0.4], ("sac_her", 0): [0.1, 0.1]}
    for (agent, seed), curve in curves.items():
        run = tmp_path / "FetchPush-v4" / agent / f"seed_{seed}"
        run.mkdir(parents=True)
        evaluations = np.arange(1, len(curve) + 1)
        summary = {"seed": seed, "steps": 10 * len(curve), "success_final": 0.0, "success_any": curve[-1],
                   "train_seconds": 1.0, "curve_timesteps": (10 * evaluations).tolist(),
                   "curve_train_seconds": (60.0 * evaluations).tolist(), "curve_success_any": curve,
                   "curve_success_final": [0.0] * len(curve)}  # fmt: skip
        if agent == "contrastive_rl":  # the baseline's summaries predate time at goal
            summary["time_at_goal"] = 0.2 + 0.2 * seed
        (run / "summary.json").write_text(json.dumps(summary))
    (tmp_path / "zero_action_FetchPush-v4_seed_0.json").write_text("[0.1, 0.0, 0.1, 0.5]")
    table = write_report(suite, tmp_path)
    over = {row.split("|")[2].strip(): row.split("|")[-2].strip() for row in table.splitlines() if row.startswith("| Fetch")}
    # Seed 0 alone has a floor: (0.0 + 0.2 + 0.2) / 3 over its 3 evaluations (fewer than 5, so first = last).
    assert over == {"contrastive_rl": "+0.13 / +0.13 (1 of 2 seeds)", "sac_her": "+0.05 / +0.05"}
    at_goal = {row.split("|")[2].strip(): row.split("|")[7].strip() for row in table.splitlines() if row.startswith("| Fetch")}
    assert at_goal == {"contrastive_rl": "0.30 ± 0.10", "sac_her": "-"}
    (tmp_path / "zero_action_FetchPush-v4_seed_1.json").write_text("[0.0, 0.0, 0.2]")
    table = write_report(suite, tmp_path)
    assert "| +0.17 / +0.17 |" in table  # the mean of seed 0's +0.13 and seed 1's +0.20
    assert (tmp_path / "curves_FetchPush-v4.png").exists()


def test_report_reads_wall_clock_runs_by_thirds_of_their_training_minutes(tmp_path):
    suite = Suite({"FetchPush-v4": Task(1000, 10, max_minutes=3)}, ["contrastive_rl"], [0, 1])
    # Seed 1 is slower: its runs end at different env steps, and the budget's last evaluation comes after 3 minutes.
    minutes = {0: [0.5, 1.0, 1.5, 2.0, 2.5, 3.1], 1: [0.9, 1.8, 2.7, 3.05]}
    for seed, at in minutes.items():
        run = tmp_path / "FetchPush-v4" / "contrastive_rl" / f"seed_{seed}"
        run.mkdir(parents=True)
        curve = [0.1 * (i + 1) for i in range(len(at))]
        summary = {"seed": seed, "steps": 10 * len(at), "success_final": 0.0, "success_any": curve[-1],
                   "train_seconds": 180.0, "curve_timesteps": [10 * (i + 1) for i in range(len(at))],
                   "curve_train_seconds": [60 * m for m in at], "curve_success_any": curve,
                   "curve_success_final": [0.0] * len(at)}  # fmt: skip
        (run / "summary.json").write_text(json.dumps(summary))
        (tmp_path / f"zero_action_FetchPush-v4_seed_{seed}.json").write_text(json.dumps([0.1] * 6))
    table = write_report(suite, tmp_path)
    row = next(line for line in table.splitlines() if line.startswith("| FetchPush-v4 | contrastive_rl | 3 |"))
    # Seed 0 over its floor: 0.0 | 0.1, 0.2 | 0.3, 0.4, 0.5; seed 1: 0.0 | 0.1 | 0.2, 0.3.
    np.testing.assert_allclose([float(cell) for cell in row.split("|")[4:7]], [0.0, 0.125, 0.325], atol=0.0051)
    (tmp_path / "zero_action_FetchPush-v4_seed_1.json").write_text(json.dumps([0.1] * 3))  # short of seed 1's last
    table = write_report(suite, tmp_path)
    row = next(line for line in table.splitlines() if line.startswith("| FetchPush-v4 | contrastive_rl | 3 |"))
    assert row.split("|")[6].strip() == "-" and np.isclose(float(row.split("|")[5]), 0.125, atol=0.0051)


def test_the_floor_is_drawn_to_the_longest_runs_last_evaluation_and_no_further():
    runs = {"a": [{"curve_timesteps": [10, 20, 30]}], "b": [{"curve_timesteps": [10, 20]}, {"curve_timesteps": [10]}]}
    steps, floor = floor_curve({0: [0.1] * 10, 1: [0.3, 0.3, 0.5, 0.3]}, runs, eval_freq=10)
    np.testing.assert_array_equal(steps, [10, 20, 30])  # the floors hold more evaluations than any run made
    np.testing.assert_allclose(floor, [0.2, 0.2, 0.3])
    steps, floor = floor_curve({0: [0.1, 0.2]}, runs, eval_freq=10)  # a floor shorter than the runs
    np.testing.assert_array_equal(steps, [10, 20])
    np.testing.assert_allclose(floor, [0.1, 0.2])


def test_report_draws_no_curves_for_a_task_with_no_runs(tmp_path):
    suite = Suite({"FetchPush-v4": Task(20, 10), "FetchReach-v4": Task(20, 10)}, ["contrastive_rl"], [0])
    run = tmp_path / "FetchPush-v4" / "contrastive_rl" / "seed_0"
    run.mkdir(parents=True)
    summary = {"seed": 0, "steps": 20, "success_final": 0.0, "success_any": 0.1, "train_seconds": 1.0,
               "curve_timesteps": [10, 20], "curve_success_any": [0.0, 0.1], "curve_success_final": [0.0, 0.0]}  # fmt: skip
    (run / "summary.json").write_text(json.dumps(summary))
    table = write_report(suite, tmp_path)
    assert "| FetchPush-v4 | contrastive_rl |" in table and "FetchReach-v4" not in table
    assert [path.name for path in tmp_path.glob("curves_*.png")] == ["curves_FetchPush-v4.png"]


def test_curves_keep_a_longer_seeds_remainder_beside_the_common_mean():
    import matplotlib.pyplot as plt

    short = {"curve_timesteps": [10, 20], "curve_train_seconds": [60.0, 120.0], "curve_success_any": [0.0, 0.2]}
    long = {"curve_timesteps": [10, 20, 30, 40], "curve_train_seconds": [120.0, 180.0, 240.0, 300.0],
            "curve_success_any": [0.2, 0.4, 0.6, 0.8]}  # fmt: skip
    fig, (by_steps, by_minutes) = plt.subplots(1, 2)
    plot_seeds(by_steps, [short, long], "curve_success_any", "curve_timesteps", 1.0, label="agent")
    plot_seeds(by_minutes, [short, long], "curve_success_any", "curve_train_seconds", 1 / 60, label="agent")
    mean, rest = by_steps.get_lines()
    np.testing.assert_allclose(mean.get_xydata(), [[10, 0.1], [20, 0.3]])
    # The longer seed goes on from its own last common evaluation, in the mean's colour.
    np.testing.assert_allclose(rest.get_xydata(), [[20, 0.4], [30, 0.6], [40, 0.8]])
    assert rest.get_color() == mean.get_color()
    mean, rest = by_minutes.get_lines()
    np.testing.assert_allclose(mean.get_xdata(), [1.5, 2.5])  # the seeds' mean wall-clock, in minutes
    np.testing.assert_allclose(rest.get_xdata(), [3.0, 4.0, 5.0])
    plt.close(fig)


def test_image_eval_env_has_the_wrappers_sb3_gives_the_training_env():
    env, eval_env = make_envs("sb3_contrastive/PointSpiral11x11Image-v0", normalize=False, gamma=0.99, seed=0)
    model = ContrastiveRL("MultiInputPolicy", env, buffer_size=1_000, learning_starts=0)
    # SB3 moves the training env's image channels first; EvalCallback warns unless the evaluation env matches.
    assert type(model.get_env()) is type(eval_env)
    assert eval_env.observation_space == model.observation_space
    assert eval_env.reset()["observation"].shape == (1, 3, 64, 64)


def test_zero_action_floor_sees_the_episodes_train_eval_evaluates_on():
    class ZeroPolicy:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.zeros((1, 4), dtype=np.float32), None

    _, eval_env = make_envs("FetchPush-v4", normalize=False, gamma=0.99, seed=3)
    rates = [evaluate_success(ZeroPolicy(), eval_env, n_eval_episodes=20)["success_any"] for _ in range(3)]
    assert zero_action_success("FetchPush-v4", evaluations=3, eval_episodes=20, seed=3) == rates
    # Another seed's episodes give another floor: the comparison above tells episodes apart.
    assert zero_action_success("FetchPush-v4", evaluations=3, eval_episodes=20, seed=4) != rates


def test_suite_floors_cover_the_longest_run_and_extend_the_floors_there(tmp_path):
    suite = Suite({"sb3_contrastive/PointReach-v0": Task(100, 10, eval_episodes=2)}, ["contrastive_rl", "sac_her"], [0, 1])
    # Seed 0's runs evaluated 3 and 4 times, seed 1's once; seed 0 has a floor of 2 evaluations already.
    for agent, seed, evaluations in (("contrastive_rl", 0, 3), ("sac_her", 0, 4), ("sac_her", 1, 1)):
        run = tmp_path / "sb3_contrastive_PointReach-v0" / agent / f"seed_{seed}"
        run.mkdir(parents=True)
        (run / "summary.json").write_text(json.dumps({"curve_success_any": [0.0] * evaluations}))
    floor_0 = tmp_path / "zero_action_sb3_contrastive_PointReach-v0_seed_0.json"
    floor_0.write_text(json.dumps(zero_action_success("sb3_contrastive/PointReach-v0", 2, 2, 0)))
    assert suite_floors(suite, tmp_path, tasks=["FetchPush-v4"]) == [], "only the tasks asked for"
    written = suite_floors(suite, tmp_path, workers=2)
    assert sorted(path.name for path in written) == [floor_0.name, floor_0.name.replace("seed_0", "seed_1")]
    assert json.loads(floor_0.read_text()) == zero_action_success("sb3_contrastive/PointReach-v0", 4, 2, 0)
    assert len(json.loads(floor_0.with_name(floor_0.name.replace("seed_0", "seed_1")).read_text())) == 1
    assert suite_floors(suite, tmp_path) == [], "long enough: left as they are"
    # A floor that the env no longer gives is not extended silently.
    floor_0.write_text(json.dumps([2.0]))
    with pytest.raises(ValueError, match="delete the file"):
        suite_floors(suite, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("launcher", ["submitit", "ray"])
def test_cluster_launchers_run_a_job(tmp_path, launcher):
    """Real submitit (its local executor where there is no Slurm) and a real local Ray cluster."""
    jobs = suite_jobs(Suite(TINY.tasks, ["contrastive_rl"], [3]), tmp_path)
    if launcher == "ray":
        import ray

        ray.init(num_cpus=1, include_dashboard=False)
        try:
            launch(jobs, "ray")
        finally:
            ray.shutdown()
    else:
        launch(jobs, "submitit", submitit_folder=tmp_path / "submitit")
        assert list((tmp_path / "submitit").iterdir())
    assert json.loads((jobs[0].out / "summary.json").read_text())["seed"] == 3


def test_train_eval_initialises_the_towers_from_a_zip(tmp_path):
    _, hyperparams = load_hyperparams("sb3_contrastive/PointReach-v0")
    source = ContrastiveRL(
        "MultiInputPolicy",
        gym.make("sb3_contrastive/PointReach-v0"),
        policy_kwargs=hyperparams["policy_kwargs"],
        seed=1,
        device="cpu",
    )
    source.save(tmp_path / "source")
    # No gradient step before the end (learning_starts > steps): the saved towers are the source's.
    summary = train_eval(
        "sb3_contrastive/PointReach-v0", 0, tmp_path / "run", steps=200, overrides={"learning_starts": 1_000},
        eval_freq=100, eval_episodes=2, init_from=tmp_path / "source.zip",
    )  # fmt: skip
    model = ContrastiveRL.load(tmp_path / "run" / "model.zip")
    for part in ("phi_heads", "psi_heads", "psi_extractor"):
        for key, value in getattr(source.critic, part).state_dict().items():
            assert th.equal(getattr(model.critic, part).state_dict()[key], value), (part, key)
    assert summary["init_from"].endswith("source.zip") and len(summary["curve_success_any"]) == 2
    # Without init_from the towers keep their own initialisation.
    train_eval("sb3_contrastive/PointReach-v0", 0, tmp_path / "fresh", 200, {"learning_starts": 1_000}, 100, 2)
    fresh = ContrastiveRL.load(tmp_path / "fresh" / "model.zip")
    source_phi, fresh_phi = source.critic.phi_heads.state_dict(), fresh.critic.phi_heads.state_dict()
    assert not all(th.equal(fresh_phi[key], value) for key, value in source_phi.items())


def test_gpu_check_measures_every_figure_on_cpu():
    from benchmarks.gpu_check import TASKS, check

    results = check("cpu", seconds=0.2, n_envs=2, batch_size=16)
    for name in TASKS:
        assert results[f"{name}_updates_per_second"] > 0 and results[f"{name}_env_steps_per_second"] > 0
    # A gradient update of the image towers (Nature CNN) costs more than one of the state MLPs.
    assert results["image_updates_per_second"] < results["state_updates_per_second"]


@pytest.mark.slow
def test_speed_times_each_collection_loop_on_the_same_entry():
    from benchmarks.speed import LOOPS, collection_loops

    small = {"learning_starts": 100, "batch_size": 32}
    loops = collection_loops("sb3_contrastive/PointReach-v0", steps=100, rounds=2, warm_up=50, overrides=small)
    assert list(loops) == list(LOOPS) and all(row["env_steps_per_s"] > 0 for row in loops.values())
    assert next(iter(loops.values()))["ratio"] == 1.0


def test_a_loop_of_shorter_rollouts_keeps_the_updates_per_env_step():
    from benchmarks.speed import Loop, loop_settings

    entry = {"train_freq": 16, "gradient_steps": 32, "batch_size": 256}
    short = loop_settings(entry, Loop("subproc", True, 1, rollout_steps=1))
    assert short == {**entry, "train_freq": 1, "gradient_steps": 2, "step_envs_while_training": True}
    assert loop_settings(entry, Loop("dummy", False, 1)) == {**entry, "step_envs_while_training": False}
    with pytest.raises(ValueError, match="cannot keep 8 updates per 16 steps"):
        loop_settings({"train_freq": 16, "gradient_steps": 8}, Loop("subproc", True, 1, rollout_steps=1))


@pytest.mark.slow
def test_the_profile_splits_an_env_step_into_parts_none_counted_twice():
    from benchmarks.speed import PROFILE_PARTS, profile_entry

    small = {"learning_starts": 100, "batch_size": 32}
    profile = profile_entry("sb3_contrastive/PointReach-v0", steps=200, warm_up=50, overrides=small)
    parts = {name: row for name, row in profile.items() if name != "total"}
    assert set(PROFILE_PARTS) < set(parts)
    # A part counted twice (a function inside another's time) would leave the rest below zero.
    assert all(row["ms_per_env_step"] >= 0 for row in parts.values())
    assert parts["physics (the envs' step)"]["ms_per_env_step"] > 0 and parts["backward"]["ms_per_env_step"] > 0
    assert 0 < profile["total"]["matmul_share_of_update_ops"] < 1


def test_her_update_costs_scale_with_the_batch():
    from stable_baselines3 import SAC

    from benchmarks.speed import her_update_costs

    costs = her_update_costs({"small": (SAC, 32, [16]), "twice the batch": (SAC, 64, [16])})
    assert costs["twice the batch"]["gflop"] == pytest.approx(2 * costs["small"]["gflop"], rel=0.05)
    assert all(row["ms"] > 0 and row["floor_ms"] > 0 for row in costs.values())


@pytest.mark.slow
def test_train_eval_vectorises_wraps_merges_policy_kwargs_and_keeps_its_wall_clock_budget(tmp_path):
    overrides = {
        "n_envs": 2, "vec_env_class": "subproc", "env_wrapper": "sb3_contrastive.envs.state_goals.FetchStateGoal",
        "learning_starts": 50, "buffer_size": 5_000, "batch_size": 16, "policy_kwargs": {"repr_dim": 8},
    }  # fmt: skip
    summary = train_eval(
        "FetchPush-v4", 0, tmp_path / "run", 10**6, overrides, eval_freq=100, eval_episodes=1, max_minutes=0.5
    )
    assert summary["n_envs"] == 2 and 100 <= summary["steps"] < 10**6, "the budget stopped it"
    assert summary["device"] == "cpu", "the benchmarks train on the CPU unless told otherwise"
    assert 30 <= summary["train_seconds"] < 60
    seconds = summary["curve_train_seconds"]
    assert len(seconds) == len(summary["curve_timesteps"]) >= 1 and seconds == sorted(seconds) and seconds[-1] < 31
    model = ContrastiveRL.load(tmp_path / "run" / "model.zip")
    assert model.observation_space["desired_goal"].shape == (25,), "trained on the wrapper's whole-state goals"
    assert model.policy_kwargs["repr_dim"] == 8 and model.policy.critic.phi_heads[0][-1].out_features == 8
    # Each evaluation is eval_freq env steps apart, counted over both envs.
    assert np.diff(summary["curve_timesteps"]).tolist() == [100] * (len(seconds) - 1)
    with pytest.raises(ValueError, match="vec_env_class"):
        train_eval("FetchPush-v4", 0, tmp_path / "bad", 100, {"vec_env_class": "threads"})


@pytest.mark.parametrize("agent", list(AGENTS))
def test_every_agents_command_reads_back_its_settings(agent):
    """A job's --set holds its settings as train_eval reads them back, activation classes included (JAXGCRL's SiLU)."""
    command = Job("FetchPush-v4", agent, 0, Task(100, 50), RESULTS / "unused").command()
    assert evaluate_strings(parse_overrides(command[command.index("--set") + 1 :])) == AGENTS[agent][1]


def test_report_tabulates_each_agent_at_its_milestones(tmp_path):
    suite = Suite({"FetchPush-v4": Task(300, 100, milestones=(100, 300))}, ["contrastive_rl"], [0, 1])
    for seed, steps in ((0, [100, 200, 300]), (1, [100, 200])):  # seed 1 has not reached 300 steps yet
        run = tmp_path / "FetchPush-v4" / "contrastive_rl" / f"seed_{seed}"
        run.mkdir(parents=True)
        curve = {key: [0.1 * (seed + 1) * i for i in range(1, len(steps) + 1)] for key in MILESTONE_CURVES}
        summary = {"seed": seed, "steps": steps[-1], "success_final": 0.0, "success_any": 0.0, "train_seconds": 1.0,
                   "curve_timesteps": steps, **curve}  # fmt: skip
        (run / "summary.json").write_text(json.dumps(summary))
    table = write_report(suite, tmp_path)
    row = next(line for line in table.splitlines() if line.startswith("| FetchPush-v4 | contrastive_rl |") and "/" in line)
    # At 100 steps: the means of seed 0's 0.1 and seed 1's 0.2 for every metric; at 300 only seed 0 has evaluated.
    assert row.split("|")[3:5] == [" 0.15 / 0.15 / 0.15 / 0.15 ", " - "]


def test_report_draws_each_agents_final_distance_across_a_sweep(tmp_path):
    tasks = {f"sb3_contrastive/SawyerPushGoalDims{k}-v0": Task(100, 50) for k in (1, 3)}
    suite = Suite(tasks, ["contrastive_rl", "model_based"], [0, 1], distance_figure=True)
    distances = {("contrastive_rl", 0): [0.1, 0.3], ("contrastive_rl", 1): [0.2, 0.5], ("model_based", 0): [0.4, 0.6]}
    for (agent, seed), per_task in distances.items():
        for env_id, distance in zip(tasks, per_task, strict=True):
            run = tmp_path / env_id.replace("/", "_") / agent / f"seed_{seed}"
            run.mkdir(parents=True)
            summary = {"seed": seed, "steps": 100, "success_final": 0.0, "success_any": 0.0, "train_seconds": 1.0,
                       "final_distance": distance, "curve_timesteps": [50, 100], "curve_success_any": [0.0, 0.0],
                       "curve_success_final": [0.0, 0.0]}  # fmt: skip
            (run / "summary.json").write_text(json.dumps(summary))
    write_report(suite, tmp_path)
    points = final_distances(suite, tmp_path)
    np.testing.assert_allclose(points["contrastive_rl"], [(0, 0.15, 0.05, 2), (1, 0.4, 0.1, 2)])
    np.testing.assert_allclose(points["model_based"], [(0, 0.4, 0.0, 1), (1, 0.6, 0.0, 1)])
    assert (tmp_path / "final_distance.png").stat().st_size > 0


def _pushed_episode(objects: list[list[float]], grippers: list[list[float]], successes: list[bool]) -> Episode:
    observation = np.concatenate([np.array(grippers), np.array(objects), np.zeros((len(objects), 19))], axis=1)
    goals = np.tile([1.3, 0.75, 0.42], (len(objects), 1))
    return Episode(
        {"observation": observation, "achieved_goal": np.array(objects), "desired_goal": goals},
        np.zeros((len(objects) - 1, 4)),
        {SUCCESS_KEY: np.array(successes)},
    )


def test_object_metrics_follow_the_block_to_the_goal_past_it_and_off_the_table():
    # The block starts 0.2 m from the goal, is pushed to within 5 cm, then on, and falls 0.1 m; the gripper touches it.
    objects = [[1.1, 0.75, 0.42], [1.2, 0.75, 0.42], [1.27, 0.75, 0.42], [1.45, 0.75, 0.32]]
    grippers = [[1.0, 0.75, 0.5], [1.17, 0.75, 0.42], [1.24, 0.75, 0.42], [1.4, 0.75, 0.42]]
    metrics = object_metrics(_pushed_episode(objects, grippers, [False, True, False]), slice(0, 3), slice(3, 6))
    assert np.isclose(metrics["start_distance"], 0.2) and np.isclose(metrics["closest_distance"], 0.03)
    assert np.isclose(metrics["final_distance"], np.hypot(0.15, 0.1))
    assert np.isclose(metrics["closest_gripper_distance"], 0.03)
    flags = ("moved", "came_closer", "reached", "left_goal", "left_table", "gripper_reached")
    assert [metrics[flag] for flag in flags] == [1.0] * 6
    # A block left where it was, the gripper passing 10 cm away: every flag is down.
    still = object_metrics(_pushed_episode([objects[0]] * 4, [[1.1, 0.85, 0.42]] * 4, [False] * 3), slice(0, 3), slice(3, 6))
    assert [still[flag] for flag in flags] == [0.0] * 6 and np.isclose(still["closest_gripper_distance"], 0.1)
    without_infos = Episode(_pushed_episode(objects, grippers, [False] * 3).observations, np.zeros((3, 4)))
    with pytest.raises(ValueError, match="info_keys"):
        object_metrics(without_infos, slice(0, 3), slice(3, 6))


def test_at_goal_metrics_score_the_policys_next_action_against_stopping_where_the_block_first_reaches_the_goal():
    env = FetchStateGoal(gym.make("FetchPush-v4"))  # the paper's goal: gripper and block at the target
    model = ContrastiveRL("MultiInputPolicy", env, seed=0)
    target = np.array([1.3, 0.75, 0.42])
    objects = [[1.1, 0.75, 0.42], [1.28, 0.75, 0.42], [1.3, 0.75, 0.42], [1.45, 0.75, 0.42]]
    grippers = [[1.0, 0.75, 0.42], [1.23, 0.75, 0.42], [1.25, 0.75, 0.42], [1.4, 0.75, 0.42]]
    episode = _pushed_episode(objects, grippers, [True, True, False])  # at the goal after the first action
    goal = np.zeros(25)
    goal[0:3] = goal[3:6] = target
    episode.observations["desired_goal"] = np.tile(goal, (4, 1))
    episode.observations["achieved_goal"] = episode.observations["observation"]  # a whole-state goal's
    episode.actions[:] = [[0.5, 0.0, 0.0, 0.0], [0.9, -0.2, 0.1, 0.0], [0.0, 0.0, 0.0, 0.0]]
    never = _pushed_episode(objects[:1] * 4, grippers[:1] * 4, [False] * 3)
    never.observations["desired_goal"] = episode.observations["desired_goal"]
    metrics = at_goal_metrics(model, [episode, never], slice(0, 3), slice(3, 6), env.success_slot)
    assert metrics is not None and metrics["at_goal"] == 0.5
    # The critic's own logit of state 1 (the first at the goal), with action 1 and with the zero action.
    state = {key: th.as_tensor(value[1:2], dtype=th.float32) for key, value in episode.observations.items()}
    with th.no_grad():
        critic_input = model.policy.critic_input(model.policy.state(state), state["desired_goal"])
        for action, key in ((episode.actions[1], "logit_policy"), (np.zeros(4), "logit_stop")):
            scaled = th.as_tensor(model.policy.scale_action(action[None]), dtype=th.float32)
            logit = model.critic(critic_input, scaled, {"desired_goal": state["desired_goal"]})[0, 0, 0].item()
            assert metrics[key] == pytest.approx(logit, rel=1e-5, abs=1e-6)
    assert metrics["policy_over_stop"] == float(metrics["logit_policy"] > metrics["logit_stop"])
    # The paper's goal puts the gripper's slots on the target, 7 cm ahead of the gripper pushing the block there.
    assert metrics["gripper_slot_to_target"] == pytest.approx(0.0)
    assert metrics["gripper_to_gripper_slot"] == pytest.approx(0.07)
    assert at_goal_metrics(model, [never], slice(0, 3), slice(3, 6)) is None


def test_buffer_episodes_give_back_the_stored_episodes_in_the_envs_units():
    episodes = collect_episodes(make_point_env(), 5, seed=0)  # 21 states each
    # Two columns of 50 rows, the episodes dealt to them in turn: the fifth wraps round its column and drops the first.
    model = ContrastiveRL("MultiInputPolicy", DummyVecEnv([make_point_env] * 2), buffer_size=100, seed=0)
    model.load_dataset(episodes[:4])
    assert model.replay_buffer is not None
    model.replay_buffer.add_episode(episodes[4].observations, model.policy.scale_action(episodes[4].actions), env_idx=0)
    drawn = buffer_episodes(model.policy, model.replay_buffer, 10, seed=0)
    found = []
    for episode in drawn:
        observation = episode.observations["observation"]
        found += [i for i, e in enumerate(episodes) if np.allclose(e.observations["observation"], observation)]
        for key, values in episodes[found[-1]].observations.items():
            np.testing.assert_allclose(episode.observations[key], values, rtol=1e-6)
        np.testing.assert_allclose(episode.actions, episodes[found[-1]].actions, atol=1e-6)
    assert sorted(found) == [1, 2, 3, 4], "every finished episode once, whole and in order, the overwritten one not"
    assert len(buffer_episodes(model.policy, model.replay_buffer, 2, seed=0)) == 2


@pytest.mark.parametrize("per_episode", [1, 4, 16])
def test_episode_chance_is_the_share_of_distinct_episodes_in_a_batch(per_episode):
    # Episodes of unequal lengths, each told apart by its commanded goal; a batch of 32 of them, independent or grouped.
    envs = [TimeLimit(PointReachEnv(), max_episode_steps=5 + 5 * seed) for seed in range(6)]
    episodes = [episode for seed, env in enumerate(envs) for episode in collect_episodes(env, 1, seed=seed)]
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), batch_size=32, buffer_size=200, seed=0)
    model.load_dataset(episodes)
    chance = critic_metrics(model, 1, per_episode)["episode_chance_categorical"]
    assert model.replay_buffer is not None
    batches = [model.replay_buffer.sample(32, transitions_per_episode=per_episode) for _ in range(2000)]
    distinct = [len(np.unique(batch.observations["desired_goal"], axis=0)) for batch in batches]
    assert abs(np.mean(distinct) / 32 - chance) < 4 * np.std(distinct) / np.sqrt(len(distinct)) / 32 + 1e-9


@pytest.mark.slow
def test_diagnose_scores_a_run_on_held_out_episodes_and_its_training_buffer(tmp_path):
    run = tmp_path / "run"
    argv = ["--env", "FetchPush-v4", "--set", "learning_starts=100", "batch_size=32", "buffer_size=5000", "--out", str(run)]
    run.mkdir()
    (run / "run.json").write_text(json.dumps({"argv": argv}))
    overrides = parse_overrides(argv[3:6])
    summary = train_eval("FetchPush-v4", 0, run, 400, overrides, eval_freq=400, eval_episodes=1, checkpoint_freq=200)
    diagnosis = diagnose(run, n_episodes=3, n_batches=2, group=8)
    assert diagnosis["steps"] == summary["steps"] and diagnosis["episodes"] == 3 and diagnosis["env"] == "FetchPush-v4"
    obj = diagnosis["object"]
    assert 0.0 <= obj["closest_distance"] <= obj["start_distance"] and obj["final_distance"] >= obj["closest_distance"]
    assert all(0.0 <= obj[flag] <= 1.0 for flag in ("moved", "came_closer", "left_table", "gripper_reached"))
    critic = diagnosis["critic"]
    assert critic["batch_size"] == 32 and critic["held_out"]["chance_categorical"] == 1 / 32
    # Three held-out episodes of 50 steps: a batch of 32 holds each with probability 1 - (2/3)^32.
    assert np.isclose(critic["held_out"]["episode_chance_categorical"], 3 * (1 - (2 / 3) ** 32) / 32)
    # Grouped by 8, a batch of 32 draws 4 episodes.
    grouped = critic["grouped"]
    assert grouped["transitions_per_episode"] == 8
    assert np.isclose(grouped["held_out"]["episode_chance_categorical"], 3 * (1 - (2 / 3) ** 4) / 32)
    pools = ("held_out", "training_buffer", "training_episodes")
    for scores in (*(critic[pool] for pool in pools), grouped["held_out"], grouped["training_episodes"]):
        assert np.isclose(scores["logit_gap"], scores["logits_pos"] - scores["logits_neg"])
        assert 0.0 <= scores["binary_accuracy"] <= 1.0 and 0.0 <= scores["categorical_accuracy"] <= 1.0
    assert critic["training_buffer_checkpoint"].endswith(f"step_{summary['steps']}"), "the finished run's buffer"
    # Overrides reach the held-out episodes' env, over the run's own settings.
    wrapper = "sb3_contrastive.envs.state_goals.FetchStateGoal"
    with pytest.raises(ValueError, match="Unknown gripper goal 'above'"):
        diagnose(run, n_episodes=1, overrides={"env_wrapper": {wrapper: {"gripper": "above"}}})
    held = diagnose(run, n_episodes=3, n_batches=2, group=8, overrides={"env_wrapper": {wrapper: {"hold": True}}})
    assert held["overrides"] == {"env_wrapper": {wrapper: {"hold": True}}} and diagnosis["overrides"] == {}


@pytest.mark.parametrize("model", [None, "gone.zip"])
def test_diagnose_without_a_model_says_which_zip_is_missing(tmp_path, monkeypatch, capsys, model):
    # A run folder whose model is not there (a checkpoint replaced while it was being copied, say): one line, no traceback.
    (tmp_path / "run.json").write_text(json.dumps({"argv": ["--env", "FetchPush-v4"]}))
    missing = tmp_path / (model or "model.zip")
    argv = ["diagnose", "--run", str(tmp_path), *(["--model", str(missing)] if model else [])]
    monkeypatch.setattr("sys.argv", argv)
    with pytest.raises(SystemExit) as exit_info:
        diagnose_main()
    assert exit_info.value.code == 2 and f"no model at {missing}:" in capsys.readouterr().err
    assert not (tmp_path / "diagnosis.json").exists()


# SB3's HER agents: the algorithms whose entries are in benchmarks/baselines/.
HER_ALGOS = [algo for algo, (_, path) in ALGORITHMS.items() if path.parent.name == "baselines"]


@pytest.mark.parametrize("algo", HER_ALGOS)
def test_her_baselines_normalise_observations_and_goals_never_rewards(algo):
    # Every entry through train_eval's own code path (run_settings, then make_envs), one env each to stay cheap.
    entries = yaml.safe_load(ALGORITHMS[algo][1].read_text())
    for env_id in entries:
        _, hyperparams, env_settings = run_settings(env_id, algo)
        assert hyperparams["replay_buffer_class"] is HerReplayBuffer, (algo, env_id)
        env, eval_env = make_envs(
            env_id, gamma=hyperparams.get("gamma", 0.99), seed=0, **{"normalize": False, **env_settings, "n_envs": 1}
        )
        if env_settings.get("normalize"):
            assert isinstance(env, VecNormalize) and env.norm_obs, (algo, env_id)
        assert not (isinstance(env, VecNormalize) and env.norm_reward), (algo, env_id)
        env.close()
        eval_env.close()


def test_tqc_her_is_rl_zoos_fetch_entries_under_the_v4_ids():
    zoo = yaml.safe_load((Path(rl_zoo3.__file__).parent / "hyperparams" / "tqc.yml").read_text())
    ours = yaml.safe_load(ALGORITHMS["tqc_her"][1].read_text())
    for task in ("FetchPush", "FetchSlide", "FetchPickAndPlace"):
        theirs = evaluate_strings(zoo[f"{task}-v1"])
        assert load_hyperparams(f"{task}-v4", "tqc_her") == (
            int(theirs["n_timesteps"]),
            {key: value for key, value in theirs.items() if key not in ("n_timesteps", "policy")},
        )
        assert ours[f"{task}-v4"]["policy"] == theirs["policy"]
    # The CPU entry keeps rl-zoo's agent and scales its compute per env step.
    _, cpu = load_hyperparams("FetchPush-v4", "tqc_her_cpu")
    _, gpu = load_hyperparams("FetchPush-v4", "tqc_her")
    assert {k: cpu[k] for k in ("gamma", "learning_rate", "tau", "replay_buffer_kwargs")} == {
        k: gpu[k] for k in ("gamma", "learning_rate", "tau", "replay_buffer_kwargs")
    }
    assert cpu["batch_size"] < gpu["batch_size"] and cpu["gradient_steps"] < cpu["train_freq"] * cpu["n_envs"]
