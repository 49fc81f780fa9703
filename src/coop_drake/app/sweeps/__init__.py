"""Parameter sweeps and gain tuning on Dask: ``coop-drake sweep`` and ``coop-drake tune``.

* :mod:`~coop_drake.app.sweeps.paths` — dotted paths over the scenario fields.
* :mod:`~coop_drake.app.sweeps.spec` — the spec file, its axes and its trials.
* :mod:`~coop_drake.app.sweeps.spec_checks` — the trial count and the fields given twice.
* :mod:`~coop_drake.app.sweeps.trial` — one trial, a pure function of its scenario.
* :mod:`~coop_drake.app.sweeps.runner` — the warm trial process of a worker (hard timeout).
* :mod:`~coop_drake.app.sweeps.engine` — the Dask client, the results table, resume.
* :mod:`~coop_drake.app.sweeps.tune` — Optuna TPE on the same engine.
* :mod:`~coop_drake.app.sweeps.plots` — heat map and scatter of a results table.
* :mod:`~coop_drake.app.sweeps.commands` — the two subcommands.
* :mod:`~coop_drake.app.sweeps.bench` — sweep throughput with 1 and 2 workers.

Dask, Optuna, pandas and pyarrow are the optional extra ``coop_drake[sweep]``; they are
imported only where used.
"""
