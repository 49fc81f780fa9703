"""The ``list`` and ``check`` subcommands of ``coop-drake``."""

from __future__ import annotations

import sys

from coop_drake.app import exit_codes
from coop_drake.app.cli import DEFAULT_SCENARIO
from coop_drake.app.commands import bad_seconds, refuse_overwriting_scenario
from coop_drake.config.model_files import list_scenarios


def add_parsers(subparsers) -> None:
    """Adds ``list`` and ``check`` to ``subparsers``, each with its handler."""
    p = subparsers.add_parser("list", help="list the shipped scenarios")
    p.set_defaults(func=_cmd_list)

    p = subparsers.add_parser(
        "check",
        help="build a scenario, solve its initial configuration, check the grasps, replay the load motion "
        "kinematically against the joint limits (exit 4 on a violation)",
    )
    p.add_argument(
        "scenario", nargs="?", default=DEFAULT_SCENARIO, help=f"scenario name or YAML path (default {DEFAULT_SCENARIO})"
    )
    p.add_argument("--json", default=None, metavar="FILE", help="also write the pre-flight report as JSON to FILE")
    p.add_argument("--duration", type=float, default=None, help="replayed time in s (default: the scenario's)")
    p.set_defaults(func=_cmd_check)


def _cmd_list(args) -> int:
    """One line per shipped scenario; a scenario whose model package is not on this machine is marked
    NEEDS, and one closing line per such package says how to give it. Never downloads."""
    from coop_drake.config.model_files import drake_default_packages, how_to_provide_package, no_package_download
    from coop_drake.config.scenario import load_scenario
    from coop_drake.errors import MissingPackageError

    needed: dict[str, list[str]] = {}
    with no_package_download():
        for name in list_scenarios():
            try:
                s = load_scenario(name)
                detail = f"k={s.num_arms} arms, load {s.load.model}: {s.description}"
            except MissingPackageError as e:  # a valid scenario whose model package is not here
                if e.package:
                    needed.setdefault(e.package, []).append(name)
                    detail = f"NEEDS package {e.package!r}, which is not on this machine: {_description(name)}"
                else:
                    detail = f"UNAVAILABLE: {e}"
            except Exception as e:
                detail = f"INVALID: {e}"
            mark = " (default)" if name == DEFAULT_SCENARIO else ""
            print(f"{name}{mark}: {detail}")
    for package, names in needed.items():
        drakes = package in drake_default_packages()
        online = "; or, online, let Drake download it: the first check or simulate does" if drakes else ""
        print(f"{', '.join(names)}: to run, {how_to_provide_package(package)}{online}")
    return exit_codes.COMPLETED


def _description(name: str) -> str:
    """The ``description:`` of a shipped scenario's file, read without validating it."""
    from coop_drake.config.model_files import scenario_path
    from coop_drake.config.scenario import load_yaml_unique_keys

    with open(scenario_path(name), encoding="utf-8") as f:
        raw = load_yaml_unique_keys(f.read(), name)
    return str(raw.get("description", "")) if isinstance(raw, dict) else ""


def _cmd_check(args) -> int:
    from coop_drake.app.output.files import check_output_file

    bad = bad_seconds("--duration", args.duration)
    if bad:
        print(f"coop-drake check: {bad}", file=sys.stderr)
        return exit_codes.BAD_INPUT

    if args.json:
        check_output_file(args.json, "--json file")  # an OutputError: exit 3 (main)
        refuse_overwriting_scenario(args.json, args.scenario, "--json file")
    from pydrake.systems.framework import DiagramBuilder

    from coop_drake.app.preflight import PREFLIGHT_VIOLATION_EXIT_CODE, preflight_check
    from coop_drake.config.scenario import load_scenario
    from coop_drake.plant.cooperative_plant import AddCooperativePlant, AddStackedArmPorts
    from coop_drake.plant.initial_configuration import (
        ORIENTATION_TOLERANCE,
        POSITION_TOLERANCE,
        grasp_mismatch,
        set_initial_configuration,
        solve_initial_configuration,
    )
    from coop_drake.systems.wrist_sensor import AddWristWrenchSensor

    try:
        scenario = load_scenario(args.scenario)
        builder = DiagramBuilder()
        cooperative_plant = AddCooperativePlant(builder, scenario)
        AddStackedArmPorts(builder, cooperative_plant)
        AddWristWrenchSensor(builder, cooperative_plant)
        diagram = builder.Build()
        config = solve_initial_configuration(scenario)
    except (FileNotFoundError, ValueError, RuntimeError) as e:
        print(f"coop-drake check: {e}", file=sys.stderr)
        return exit_codes.BAD_INPUT
    context = diagram.CreateDefaultContext()
    plant_context = cooperative_plant.plant.GetMyMutableContextFromRoot(context)
    set_initial_configuration(cooperative_plant, plant_context, config)
    ep, eo = grasp_mismatch(cooperative_plant, plant_context)
    systems = diagram.GetSystems()
    n_in = sum(s.num_input_ports() for s in systems)
    n_out = sum(s.num_output_ports() for s in systems)
    print(f"scenario {scenario.name}: k={cooperative_plant.k} arms {cooperative_plant.arm_names}, "
          f"n={cooperative_plant.n} joints {cooperative_plant.num_joints}")
    print(f"diagram: {len(systems)} systems, {n_in} input ports, {n_out} output ports")
    for i, name in enumerate(cooperative_plant.arm_names):
        print(f"  {name}: q = {[round(float(x), 4) for x in config.q_arms[i]]}")
    ok = bool(ep.max() < POSITION_TOLERANCE and eo.max() < ORIENTATION_TOLERANCE)
    print(
        f"closed-chain grasp check: max position mismatch {ep.max():.3e} m, "
        f"max orientation mismatch {eo.max():.3e} rad -> {'OK' if ok else 'FAILED'}"
    )
    try:
        report = preflight_check(scenario, handle=cooperative_plant, initial=config, duration=args.duration)
    except (ValueError, RuntimeError) as e:
        print(f"coop-drake check: pre-flight replay: {e}", file=sys.stderr)
        return exit_codes.BAD_INPUT
    print(report.format_table())
    for message in report.warnings:
        print(f"WARNING: {message}")
    if args.json:
        report.write_json(args.json)
        print(f"wrote the pre-flight report {args.json}")
    if not ok:
        print(f"coop-drake check: scenario {scenario.name!r}: the closed-chain grasp check failed (mismatch "
              f"{ep.max():.3e} m, {eo.max():.3e} rad)", file=sys.stderr)
        return exit_codes.BAD_INPUT
    if not report.ok:
        problems = report.warnings
        more = f" (and {len(problems) - 1} more, listed above)" if len(problems) > 1 else ""
        print(f"coop-drake check: scenario {scenario.name!r}: the pre-flight replay found {len(problems)} "
              f"problem(s): {problems[0]}{more}", file=sys.stderr)
        return PREFLIGHT_VIOLATION_EXIT_CODE
    return exit_codes.COMPLETED
