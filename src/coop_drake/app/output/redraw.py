"""``coop-drake plot RUN_DIR``: every standard figure redrawn from a saved log.

The log is read with :func:`coop_drake.app.simulation.load_log`: a finished run's
``log.npz``, an interrupted run's (its ``log.npz`` holds everything up to the stop),
or the streamed ``log.stream/`` of a run that is still going or was killed. So the
figures never depend on a live run.
"""

from __future__ import annotations

from pathlib import Path

from coop_drake.app.output.figures import FIGURES, initial_weight_rate, write_plots
from coop_drake.app.output.files import prepare_output_folder
from coop_drake.app.output.log import load_log


def redraw_plots(run_dir, output=None, *, csv: bool = False) -> tuple:
    """Redraws the PNG plots of :data:`coop_drake.app.output.figures.FIGURES` from the log in ``run_dir``.

    Args:
        run_dir: a ``coop-drake simulate`` output folder, a ``log.npz`` or a
            ``log.stream`` folder.
        output: the folder to write into (default: ``run_dir``, or the folder of a
            ``log.npz`` or a streamed log's folder given as ``run_dir``; never a streamed
            log's folder). The folder is not locked: a run may still be streaming into
            it; each file is written atomically.
        csv: also write the tidy table ``log.csv`` (:func:`coop_drake.app.output.log_table.write_csv`).

    Returns:
        ``(log, written paths)``; λ of the tracking figure's envelope is the
        logged λ_t at t = 0 (:func:`coop_drake.app.output.figures.initial_weight_rate`).

    A figure whose signals the log lacks (a ``control`` log has no parameter estimates nor
    internal forces) is not drawn: :func:`coop_drake.app.output.figures.missing_figures`
    names them.

    Raises:
        FileNotFoundError: nothing at ``run_dir``.
        LogError: ``run_dir`` holds no log or not one this version reads
            (:func:`~coop_drake.app.output.log.load_log`).
        OutputError: the output folder cannot be used, a file not be written, or a
            file it would write is the log read (nothing is written then).
    """
    from coop_drake.app.output.log_stream import HEADER_FILE

    source = Path(run_dir)
    log = load_log(source)
    if output is None:  # a run's folder, or the folder of its log.npz or streamed log
        output = source if source.is_dir() and not (source / HEADER_FILE).exists() else source.parent
    files = tuple(FIGURES) + (("log.csv",) if csv else ())
    _refuse_overwriting(source, Path(output), files)
    with prepare_output_folder(output, files=files, lock=False):
        paths = write_plots(log, output, lam=initial_weight_rate(log))
        if csv:
            from coop_drake.app.output.log_table import write_csv

            paths.append(write_csv(log, Path(output) / "log.csv"))
    return log, paths


def _refuse_overwriting(source: Path, output: Path, files: tuple) -> None:
    """Refuses an output that would replace the log read (e.g. ``--output`` the log file
    itself, or a log file named like a figure), or a streamed log's folder."""
    from coop_drake.app.output.log_stream import HEADER_FILE
    from coop_drake.errors import OutputError

    try:
        is_stream = (output / HEADER_FILE).exists()
    except OSError:  # e.g. a name too long: prepare_output_folder names it
        is_stream = False
    if is_stream:
        raise OutputError(f"output folder {output} is a streamed log's folder (simulate removes it once its log.npz "
                          "is written, with anything in it); choose another --output, e.g. the run's folder")
    log_file = source.resolve()
    for name in files:
        try:
            target = (output / name).resolve()
        except OSError:
            continue
        if target == log_file:
            raise OutputError(f"{output / name} would replace the log {source} being read; choose another --output")
