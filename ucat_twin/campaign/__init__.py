"""Campaigns: many runs of varied scenarios, on all cores or a Dask cluster, stored in SQLite.

- :mod:`.spec`: the campaign file (TOML, data only), validated field by field; its design (grid
  or a seeded quasi-random design) expanded into sample scenarios, each validated by the scenario
  loader.
- :mod:`.runner`: the narrow interface ``run_samples(tasks) -> rows`` that runs samples and
  returns their metrics: the samples grouped by plant (one compiled model, control period, time
  step) and stepped as lockstep batches of :class:`ucat_twin.sim.engine.Engine`.
- :mod:`.store`: the SQLite store (one row per sample, resume, CSV export).
- :mod:`.driver`: the campaign driver (a ``distributed.Client`` on a ``LocalCluster`` or an
  existing scheduler; tasks are chunks of samples, one plant's samples together).
- :mod:`.maps`: the robustness maps and the markdown summary.
"""
