"""The subcommands of ``coop-drake`` (:mod:`coop_drake.app.cli`), registered all in one way.

Every command module exposes ``add_parsers(subparsers)``, which adds its subcommands to
``subparsers`` and sets each one's handler with ``set_defaults(func=handler)``; a handler
takes the parsed arguments and returns the exit status
(:mod:`coop_drake.app.exit_codes`). :data:`coop_drake.app.cli.COMMAND_MODULES` lists the
modules in the order of ``coop-drake --help``:

* :mod:`~coop_drake.app.commands.scenarios` — ``list``, ``check``;
* :mod:`~coop_drake.app.commands.simulate` — ``simulate``, ``plot``;
* :mod:`~coop_drake.app.commands.studies` — ``experiment``, ``faults``, ``bench``;
* :mod:`coop_drake.app.hardware.commands` — ``hardware-sim``, ``control``;
* :mod:`coop_drake.app.sweeps.commands` — ``sweep``, ``tune``.

To add a command: write its handler and its ``add_parsers`` (or add it to one of these),
and list a new module in ``COMMAND_MODULES``.
"""

from __future__ import annotations


def bad_seconds(name: str, value) -> str | None:
    """A message if ``value`` (a parsed option) is not a finite number of seconds > 0, else None
    (the one check of :func:`~coop_drake.numerics.checks.positive_seconds`; imported only for a
    given value, as importing :mod:`coop_drake.numerics` imports numba)."""
    if value is None:
        return None
    from coop_drake.numerics.checks import positive_seconds

    try:
        positive_seconds(name, value)
    except ValueError as e:
        return str(e)
    return None


def refuse_overwriting_scenario(output, scenario, what: str) -> None:
    """Raises OutputError (exit 3) when the output file ``output`` is the scenario's own file
    (``check s.yaml --json s.yaml`` would replace the scenario by its report). A scenario that
    does not resolve is left to the command's own error."""
    import os

    from coop_drake.config.model_files import scenario_path
    from coop_drake.errors import OutputError

    try:
        source = scenario_path(scenario)
    except (FileNotFoundError, TypeError, ValueError):
        return
    if os.path.exists(output) and os.path.samefile(output, source):
        raise OutputError(f"{what} {output} is the scenario file {source}: writing it would replace the scenario; "
                          "give another file name")
