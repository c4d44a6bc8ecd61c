"""Experiments: design with every designer, evaluate with the same simulation seeds, report.

`run_experiment(out_dir, settings)` (or the CLI `transitnet experiment`) writes results.csv,
summary.md, bars.png, maps/*.png and designs/*.json into out_dir; `grid` holds the settings
and jobs, `results_table` results.csv, `pool` the worker processes, `reports` every report,
`run_folder` the folder rules shared with `benchmark` and `training`; several fleet budgets are
`runner.run_frontier`, several simulation budgets `anytime.run_anytime`. See `runner` for the
guarantees: one running experiment per folder (an OS lock), every row computed from its saved
design file, a resume only against the same inputs (experiment.json fingerprints the city data
and every setting a row depends on), a damaged results.csv checked row by row.
"""

__all__ = ["ALL_DESIGNERS", "ExperimentSettings", "plan_jobs", "run_experiment"]


def __getattr__(name):
    """The runner's names, imported when first used: `experiments.run_folder` and
    `experiments.training` load without the designers behind the runner."""
    if name in __all__:
        import importlib

        module = "runner" if name == "run_experiment" else "grid"
        return getattr(importlib.import_module(f"transitnet.experiments.{module}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
