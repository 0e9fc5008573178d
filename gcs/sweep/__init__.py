"""``gcs sweep``: scenarios x schemes x rates x seeds on Dask, resumable (docs/sweeps.md).

- :mod:`gcs.sweep.spec`: the sweep file, validated and expanded into points and tasks.
- :mod:`gcs.sweep.keys`: a task's key (resolved scenario, seed, project version).
- :mod:`gcs.sweep.task`: what a worker runs, one seed into ``DIR/runs/<KEY>/``, atomically.
- :mod:`gcs.sweep.table`: runs.csv and summary.csv from the runs.
- :mod:`gcs.sweep.run`: the driver (cluster, skip done, submit, progress, Ctrl-C).
- :mod:`gcs.sweep.command`: the command line.

Nothing here imports Dask at import time: ``gcs`` starts as fast without it.
"""
