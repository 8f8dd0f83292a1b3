"""What the algorithm computes and what it saved stay as they were: zips and short-run losses recorded before the split."""

import json
from pathlib import Path

import numpy as np
import pytest

from sb3_contrastive import ContrastiveRL
from tests.fixtures.make_fixtures import RUNS, offline_gcbc_losses, short_run_losses

FIXTURES = Path(__file__).parent / "fixtures"
RECORDED = json.loads((FIXTURES / "short_run_losses.json").read_text())


@pytest.mark.parametrize("name", ["state", "image"])
def test_zips_saved_before_the_split_load_without_an_env_and_predict_the_same_actions(name):
    predictions = np.load(FIXTURES / "predictions.npz")
    model = ContrastiveRL.load(FIXTURES / f"{name}_policy.zip", device="cpu")
    obs = {key.removeprefix(f"{name}_"): predictions[key] for key in predictions.files if key.startswith(f"{name}_")}
    expected = obs.pop("actions")
    actions, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(actions, expected, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", [*RUNS, "gcbc_offline"])
def test_short_fixed_seed_runs_log_the_losses_recorded_before_the_split(name):
    losses = offline_gcbc_losses() if name == "gcbc_offline" else short_run_losses(*RUNS[name])
    recorded = RECORDED[name]
    assert len(losses) == len(recorded)
    # None where a configuration logs no such value (GCBC trains no critic and has no entropy term).
    assert [[v is None for v in row] for row in losses] == [[v is None for v in row] for row in recorded]
    as_array = lambda rows: np.array([[np.nan if v is None else v for v in row] for row in rows])  # noqa: E731
    # Float tolerance: other CPUs' kernels sum in another order.
    np.testing.assert_allclose(as_array(losses), as_array(recorded), rtol=1e-3, atol=1e-4, equal_nan=True)
