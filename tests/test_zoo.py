"""rl_zoo3 through our entry point: every yaml entry trains; train, enjoy and a 2-worker optuna study run for real."""

import subprocess
import sys
from pathlib import Path

import optuna
import pytest
import yaml

from benchmarks.hyperparams import load_hyperparams
from sb3_contrastive.crl import CRITIC_LOSSES

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "zoo_hyperparams" / "contrastive_rl.yml"
OFFLINE_CONF = ROOT / "zoo_hyperparams" / "contrastive_rl_offline.yml"
# Keep runs to seconds: these override the yaml through rl_zoo3's own -params.
QUICK = ["-params", "learning_starts:60", "buffer_size:5000", "batch_size:32", "gradient_steps:2"]


def zoo(*arguments: str, cwd: Path) -> subprocess.CompletedProcess:
    result = subprocess.run(
        [sys.executable, "-m", "sb3_contrastive.zoo", *arguments], cwd=cwd, capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


@pytest.mark.slow
@pytest.mark.parametrize("env_id", list(yaml.safe_load(CONF.read_text())))
def test_every_yaml_entry_trains(tmp_path, env_id):
    zoo(
        "train",
        "--algo",
        "contrastive_rl",
        "--env",
        env_id,
        "-conf",
        str(CONF),
        "-n",
        "150",
        "-f",
        "logs",
        "--seed",
        "0",
        *QUICK,
        cwd=tmp_path,
    )
    run = tmp_path / "logs" / "contrastive_rl" / f"{env_id.replace('/', '-')}_1"
    assert (run / f"{env_id.replace('/', '-')}.zip").exists() or list(run.glob("*.zip")), sorted(run.iterdir())


def test_every_registered_env_has_a_yaml_entry():
    from sb3_contrastive.envs import ENVS

    assert set(ENVS) <= set(yaml.safe_load(CONF.read_text()))


@pytest.mark.slow
def test_yaml_strings_naming_our_classes_resolve(tmp_path):
    conf = tmp_path / "custom.yml"
    conf.write_text(
        yaml.safe_dump(
            {
                "sb3_contrastive/PointReach-v0": {
                    "n_timesteps": 150,
                    "policy": "MultiInputPolicy",
                    "replay_buffer_class": "sb3_contrastive.EpisodicGoalBuffer",
                    "policy_kwargs": "dict(net_arch=[16], "
                    "features_extractor_class=sb3_contrastive.crl.policies.CombinedExtractor)",
                }
            }
        )
    )
    zoo(
        "train",
        "--algo",
        "contrastive_rl",
        "--env",
        "sb3_contrastive/PointReach-v0",
        "-conf",
        str(conf),
        "-f",
        "logs",
        *QUICK,
        cwd=tmp_path,
    )


# The paper's other agents through rl_zoo3: online GCBC (its own algorithm and yaml) and the model-based baseline
# (ContrastiveRL's entry with -params).
OTHER_AGENTS = {
    "gcbc": ("gcbc", ROOT / "zoo_hyperparams" / "gcbc.yml", []),
    # The entry's InfoNCE penalty and its -L2 energy and 16-d representations are not the density's options.
    "model_based": (
        "contrastive_rl",
        CONF,
        ["loss:'model_based'", "logsumexp_coef:0.01", "policy_kwargs:dict(net_arch=[64, 64])"],
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("agent", list(OTHER_AGENTS))
def test_the_papers_other_agents_train_through_the_zoo(tmp_path, agent):
    from sb3_contrastive import GCBC, ContrastiveRL
    from sb3_contrastive.crl.density import FutureStateModel

    algo, conf, params = OTHER_AGENTS[agent]
    quick = [item for item in QUICK if item != "-params"]
    env_id = "sb3_contrastive/PointReach-v0"
    zoo("train", "--algo", algo, "--env", env_id, "-conf", str(conf), "-n", "150", "-f", "logs", "--seed", "0",
        "-params", *quick, *params, cwd=tmp_path)  # fmt: skip
    path = next((tmp_path / "logs" / algo).glob("*/*.zip"))
    if agent == "gcbc":
        model = GCBC.load(path)
        assert not hasattr(model.policy, "critic") and model.random_goal_fraction == 0.0
    else:
        assert isinstance(ContrastiveRL.load(path).critic, FutureStateModel)


@pytest.mark.slow
def test_train_enjoy_and_parallel_optimize(tmp_path):
    env_id = "sb3_contrastive/PointReach-v0"
    zoo(
        "train",
        "--algo",
        "contrastive_rl",
        "--env",
        env_id,
        "-conf",
        str(CONF),
        "-n",
        "400",
        "-f",
        "logs",
        "--seed",
        "1",
        "--eval-freq",
        "200",
        "--eval-episodes",
        "3",
        "--save-freq",
        "200",
        "--tensorboard-log",
        "tb",
        "-P",
        *QUICK,
        cwd=tmp_path,
    )
    run = next((tmp_path / "logs" / "contrastive_rl").iterdir())
    assert (run / "evaluations.npz").exists() and list(run.glob("rl_model_*_steps.zip")) and (tmp_path / "tb").exists()

    # A fresh process loads the zip with no env for a buffer and reports the success rate.
    enjoyed = zoo(
        "enjoy",
        "--algo",
        "contrastive_rl",
        "--env",
        env_id,
        "-f",
        "logs",
        "--exp-id",
        "0",
        "-n",
        "60",
        "--no-render",
        "--deterministic",
        cwd=tmp_path,
    )
    assert "Success rate" in enjoyed.stdout

    # Two workers on one optuna journal file share a study.
    storage = tmp_path / "study.log"
    command = [
        sys.executable,
        "-m",
        "sb3_contrastive.zoo",
        "train",
        "--algo",
        "contrastive_rl",
        "--env",
        env_id,
        "-conf",
        str(CONF),
        "-optimize",
        "--n-trials",
        "1",
        "--n-jobs",
        "1",
        "--storage",
        str(storage),
        "--study-name",
        "crl",
        "--sampler",
        "random",
        "--pruner",
        "none",
        "-n",
        "300",
        "--n-evaluations",
        "1",
        "--eval-episodes",
        "2",
        "-f",
        "opt_logs",
        "--no-optim-plots",
        *QUICK,
    ]
    workers = [
        subprocess.Popen(
            [*command, "--seed", str(seed)], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        for seed in (10, 11)
    ]
    outputs = [worker.communicate(timeout=600)[0] for worker in workers]
    assert all(worker.returncode == 0 for worker in workers), outputs[0][-2000:] + outputs[1][-2000:]
    study = optuna.load_study(
        study_name="crl", storage=optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(storage)))
    )
    trials = study.get_trials(states=[optuna.trial.TrialState.COMPLETE])
    assert len(trials) == 2 and trials[0].params != trials[1].params


@pytest.mark.slow
def test_record_video_of_fetch_reach(tmp_path):
    zoo(
        "train",
        "--algo",
        "contrastive_rl",
        "--env",
        "FetchReach-v4",
        "-conf",
        str(CONF),
        "-n",
        "120",
        "-f",
        "logs",
        *QUICK,
        cwd=tmp_path,
    )
    zoo(
        "record_video",
        "--algo",
        "contrastive_rl",
        "--env",
        "FetchReach-v4",
        "-f",
        "logs",
        "--exp-id",
        "0",
        "-n",
        "60",
        "-o",
        "videos",
        "--deterministic",
        cwd=tmp_path,
    )
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000


@pytest.mark.slow
@pytest.mark.parametrize("env_id", list(yaml.safe_load(OFFLINE_CONF.read_text())))
def test_every_offline_entry_trains_and_enjoy_evaluates_it(tmp_path, env_id):
    """Each offline entry (Table 3 values) trains from a dataset made on its real env; rl_zoo3's enjoy evaluates the run."""
    import gymnasium as gym
    import gymnasium_robotics

    from sb3_contrastive.common.datasets import collect_episodes, save_episodes_npz

    gym.register_envs(gymnasium_robotics)
    save_episodes_npz(tmp_path / "data.npz", collect_episodes(gym.make(env_id, max_episode_steps=15), 3, seed=0))
    zoo(
        "train_offline",
        "--env",
        env_id,
        "-conf",
        str(OFFLINE_CONF),
        "--dataset",
        "data.npz",
        "-n",
        "20",
        "-f",
        "logs",
        "--eval-freq",
        "10",
        "--eval-episodes",
        "1",
        "-params",
        "batch_size:32",
        "n_envs:2",
        "policy_kwargs:dict(net_arch=[32], repr_dim=16, n_critics=2)",
        cwd=tmp_path,
    )
    run = tmp_path / "logs" / "contrastive_rl" / f"{env_id.replace('/', '-')}_1"
    assert (run / f"{env_id.replace('/', '-')}.zip").exists() and (run / "evaluations.npz").exists()
    from sb3_contrastive import ContrastiveRL

    assert ContrastiveRL.load(run / f"{env_id.replace('/', '-')}.zip").n_envs == 2, "the entry's n_envs builds the env"
    assert yaml.safe_load((run / env_id.replace("/", "-") / "config.yml").read_text())["bc_coef"] == 0.05
    enjoyed = zoo(
        "enjoy",
        "--algo",
        "contrastive_rl",
        "--env",
        env_id,
        "-f",
        "logs",
        "--exp-id",
        "1",
        "-n",
        "60",
        "--no-render",
        "--deterministic",
        cwd=tmp_path,
    )
    env_name = env_id.replace("/", "-")
    assert f"{env_name}_1/{env_name}.zip" in enjoyed.stdout
    if env_id.startswith("sb3_contrastive"):  # 50-step episodes: one finishes within the 60 steps
        assert "Success rate" in enjoyed.stdout
    table3 = yaml.safe_load(OFFLINE_CONF.read_text())[env_id]
    assert table3["batch_size"] == 1024 and table3["random_goal_fraction"] == 0.0
    assert "net_arch=[1024, 1024], repr_dim=16" in table3["policy_kwargs"]


@pytest.mark.parametrize("loss", list(CRITIC_LOSSES))
def test_sampler_gives_constructor_arguments_on_top_of_an_entry_for_every_loss(loss):
    from sb3_contrastive import ContrastiveRL
    from sb3_contrastive.zoo.samplers import sample_contrastive_rl_params

    fixed = {"learning_rate": 1e-3, "one_minus_gamma": 0.05, "batch_size_pow": 6, "net_arch": "small", "loss": loss}
    trial = optuna.trial.FixedTrial({**fixed, "random_goal_fraction": 0.5, "repr_dim_pow": 4})
    params = sample_contrastive_rl_params(trial, n_actions=2, n_envs=1, additional_args={})
    assert params["gamma"] == pytest.approx(0.95) and params["batch_size"] == 64 and params["loss"] == loss
    # As rl_zoo3 applies a trial: over the PointReach entry (its InfoNCE's logsumexp penalty, -L2 energy, alpha).
    _, entry = load_hyperparams("sb3_contrastive/PointReach-v0")
    model = ContrastiveRL("MultiInputPolicy", "sb3_contrastive/PointReach-v0", **{**entry, **params, "buffer_size": 1_000})
    assert model.loss == loss and model.policy.net_arch == [64, 64]
    assert model.policy.repr_dim == (64 if loss == "model_based" else 16)
