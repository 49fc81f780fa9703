"""Everything a run writes and reads back, in one package:

* :mod:`~coop_drake.app.output.files` — output folders checked and locked before a run,
  atomic writes;
* :mod:`~coop_drake.app.output.log` — the log data model (:class:`~coop_drake.app.output.log.Signal`,
  :class:`~coop_drake.app.output.log.SimulationLog`, :func:`~coop_drake.app.output.log.load_log`);
* :mod:`~coop_drake.app.output.log_stream` — the streamed log on disk;
* :mod:`~coop_drake.app.output.log_table` — the log as a tidy table (pandas, CSV);
* :mod:`~coop_drake.app.output.reporting` — the summary of a run (``summary.json``);
* :mod:`~coop_drake.app.output.figures` — the figures: the one figure constructor, the one
  save function, :data:`~coop_drake.app.output.figures.FIGURES` (the standard figures of a
  run) and :func:`~coop_drake.app.output.figures.write_plots`;
* :mod:`~coop_drake.app.output.redraw` — ``coop-drake plot``: the figures redrawn from a saved log;
* :mod:`~coop_drake.app.output.notebook_view` — a notebook's output folder and inline replay.

The names of :mod:`~coop_drake.app.output.files` are importable from here too
(``from coop_drake.app.output import atomic_write``: this package was that module).
"""

from coop_drake.app.output.files import (  # noqa: F401 - re-exported
    FREE_SPACE_MARGIN,
    LOCK_FILE_NAME,
    OutputFolder,
    atomic_write,
    atomic_write_text,
    check_free_space,
    check_output_file,
    describe_os_error,
    prepare_output_folder,
)

