"""
Train ContrastiveRL on FetchReach-v4 with the shipped hyperparameters, evaluate, save, plot.

    python -m benchmarks.fetch_reach [--seed 0] [--steps N] [--out benchmarks/results/fetch_reach/seed_0]

Writes ``model.zip``, ``curve.png`` (deterministic success over training) and ``summary.json`` into
``--out`` and prints the final success rate over 50 deterministic episodes.
"""

from benchmarks.train_eval import main

if __name__ == "__main__":
    main(env_id="FetchReach-v4", results_name="fetch_reach", description=__doc__)
