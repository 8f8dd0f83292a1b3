"""The generated results: RESULTS.md and the README's and docs' blocks are in sync with the committed summaries, a
cell is the mean over seeds of what they record, and every experiment page has its parts and links that resolve."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from benchmarks import report

PAGE_PARTS = ("**Question.**", "**Command.**", "**Commit.**", "**Results.**", "**Conclusion.**")
PAGES = sorted(report.EXPERIMENTS.glob("*.md"))


def test_results_and_blocks_are_in_sync_with_the_summaries():
    stale = [str(path) for path, text in report.generated().items() if path.read_text() != text]
    assert not stale, f"run python -m benchmarks.report: {stale}"


def test_results_md_fits_one_screen_budget():
    assert report.RESULTS_MD.stat().st_size < 20_000


def test_every_comparison_reads_committed_runs():
    for comparisons in report.FAMILIES.values():
        for comparison in comparisons:
            assert (report.EXPERIMENTS / f"{comparison.page}.md").exists(), comparison.page
            for run in comparison.runs:
                assert report.load_summaries(run), f"no seed_*/summary.json under benchmarks/results/{run.folder}"
                assert run.page is None or (report.EXPERIMENTS / f"{run.page}.md").exists(), run.page


def _summary(seed: int, success_final: float, **extra) -> dict:
    return {"env": "Task-v0", "seed": seed, "steps": 250_000, "train_seconds": 600.0 * (seed + 1),
            "success_any": 2 * success_final, "success_final": success_final, **extra}  # fmt: skip


def test_a_cell_is_the_mean_over_seeds_of_the_summaries(tmp_path, monkeypatch):
    monkeypatch.setattr(report, "RESULTS", tmp_path)
    for seed, (final, at_goal) in enumerate([(0.2, 0.1), (0.4, 0.3)]):
        folder = tmp_path / "suite" / "Task-v0" / "agent" / f"seed_{seed}"
        folder.mkdir(parents=True)
        (folder / "summary.json").write_text(json.dumps(_summary(seed, final, time_at_goal=at_goal, complete=False)))
    floors = [[0.0, 0.1], [0.2, 0.3]]
    for seed, floor in enumerate(floors):
        (tmp_path / "suite" / f"zero_action_Task-v0_seed_{seed}.json").write_text(json.dumps(floor))
    cells = report.run_cells(report.Run("ours", "suite/Task-v0/agent"))
    assert cells["final-step"] == f"0.30 ± {np.std([0.2, 0.4]):.2f}"
    assert cells["any-step"] == f"0.60 ± {np.std([0.4, 0.8]):.2f}"
    assert cells["time at goal"] == "0.20 ± 0.10"
    assert cells["minutes"] == "15" and cells["env steps"] == "250k" and cells["seeds"] == "2"
    assert cells["floor"] == f"{np.mean([np.mean(f) for f in floors]):.2f}"
    assert cells["agent"] == "ours (in progress)"  # a run that a working period stopped says so
    # Seeds stopped at different env steps show their range, not a mean that no seed ran.
    behind = json.loads((folder / "summary.json").read_text())
    (folder / "summary.json").write_text(json.dumps({**behind, "steps": 1_200_000}))
    assert report.run_cells(report.Run("ours", "suite/Task-v0/agent"))["env steps"] == "250k-1.20M"


def test_a_run_without_a_metric_or_a_floor_shows_a_dash(tmp_path, monkeypatch):
    monkeypatch.setattr(report, "RESULTS", tmp_path)
    folder = tmp_path / "suite" / "agent" / "seed_0"
    folder.mkdir(parents=True)
    (folder / "summary.json").write_text(json.dumps(_summary(0, 0.5)))
    cells = report.run_cells(report.Run("ours", "suite/agent"))
    assert cells["time at goal"] == "—" and cells["floor"] == "—" and cells["final-step"] == "0.50"
    assert report.run_cells(report.Run("ours", "suite/missing")) is None


def test_the_headline_sets_the_best_sb3_agent_beside_ours(tmp_path, monkeypatch):
    monkeypatch.setattr(report, "RESULTS", tmp_path)
    for agent, final in [("ours", 0.3), ("weak", 0.1), ("strong", 0.9), ("normalised", 1.0)]:
        folder = tmp_path / "suite" / agent / "seed_0"
        folder.mkdir(parents=True)
        (folder / "summary.json").write_text(json.dumps(_summary(0, final)))
    normalised = report.Run("normalised", "suite/normalised", True, norm_reward=True)
    runs = (
        report.Run("CRL", "suite/ours"),
        report.Run("weak", "suite/weak", True),
        report.Run("strong", "suite/strong", True),
        normalised,  # the best, but not SB3's HER configuration: labelled in the tables, out of the headline
    )
    only_normalised = report.Comparison("Other-v0", "250k", "page", (report.Run("CRL", "suite/ours"), normalised))
    comparisons = (report.Comparison("Task-v0", "250k", "page", runs), only_normalised)
    monkeypatch.setattr(report, "FAMILIES", {"family": comparisons})
    assert report.headline_table("")[2:] == [
        "| Task-v0 | 250k | 1 | 0.60 | 0.30 | strong | 0.90 | 250k | [page](experiments/page.md) |"
    ]
    assert report.left_out_of_headline() == ["Other-v0 (250k)"]
    assert report.run_cells(normalised)["agent"] == "normalised, rewards normalised"


def test_a_cited_curve_is_a_row_at_its_last_quoted_step_and_never_a_headline_agent(tmp_path, monkeypatch):
    monkeypatch.setattr(report, "RESULTS", tmp_path)
    (tmp_path / "cited").mkdir()
    curve = {
        "source": "owner/repo, file",
        "episodes": 20,
        "steps": [100_000, 200_000, 300_000],
        "success_final": [0.1, 0.6, 0.9],
    }
    (tmp_path / "cited" / "curve.json").write_text(json.dumps(curve))
    folder = tmp_path / "suite" / "ours" / "seed_0"
    folder.mkdir(parents=True)
    (folder / "summary.json").write_text(json.dumps(_summary(0, 0.3)))
    cited = report.Cited("published", "curve", (200_000, 300_000))
    comparison = report.Comparison("Task-v0", "300k", "page", (report.Run("CRL", "suite/ours"),), (cited,))
    monkeypatch.setattr(report, "FAMILIES", {"family": (comparison,)})
    row = report.family_table((comparison,), "")[-1]
    cells = "published (cited, not run here) | — | 300k | — | — | 0.90 | — | —"
    assert row == f"| Task-v0 | 300k | {cells} | [page](experiments/page.md) |"
    assert report.cited_sentences() == [
        "Cited, not run here (beside Task-v0, 300k): published, final-step success 0.60 at 200k and 0.90 at 300k env "
        "steps (20 episodes each; owner/repo, file)."
    ]
    assert len(report.headline_table("")) == 2  # no SB3 agent run here: the cited curve is not one
    with pytest.raises(ValueError, match="has no evaluation at \\[250000\\] env steps"):
        report.cited_success(report.Cited("published", "curve", (250_000,)))


def test_a_file_without_its_block_says_how_to_add_it(tmp_path):
    with pytest.raises(ValueError, match="has no generated block; add the two lines"):
        report.with_block("no block here", "x", tmp_path / "README.md")


@pytest.mark.parametrize("page", PAGES, ids=[p.stem for p in PAGES])
def test_every_experiment_page_has_its_parts_and_links_that_resolve(page: Path):
    text = page.read_text()
    positions = [text.find(part) for part in PAGE_PARTS]
    assert -1 not in positions, f"{page.name} lacks {[p for p, i in zip(PAGE_PARTS, positions, strict=True) if i < 0]}"
    assert positions == sorted(positions), f"{page.name}: the parts are not in the order {PAGE_PARTS}"
    assert re.search(r"\*\*Commit\.\*\* `[0-9a-f]{7,40}`", text), f"{page.name} names no commit"
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if not target.startswith(("http://", "https://", "#")):
            assert (page.parent / target.split("#")[0]).exists(), f"{page.name} links {target}, which does not exist"
