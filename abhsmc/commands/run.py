"""``abhsmc run SCENARIO.yaml --out metrics.json``: one tracking run described by a scenario file."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from abhsmc.errors import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", type=Path, help="scenario YAML file (see examples/scenarios/)")
    parser.add_argument("--out", type=Path, default=None,
                        help="write the run's metrics (and the parsed scenario) to this JSON file")
    parser.add_argument("--trace", type=Path, default=None,
                        help="also write the recorded signals (state, reference, torques, f, f-hat) as CSV")
    parser.add_argument("--figure", type=Path, default=None,
                        help="write the run's figure (path, x/y/theta and errors, v/omega, torques) as offline HTML")
    parser.add_argument("--mat", type=Path, default=None,
                        help="write the recorded signals as a MATLAB .mat file (the CSV trace's columns)")
    parser.add_argument("--mcap", type=Path, default=None, metavar="FILE.mcap",
                        help="write the run as an MCAP recording (ROS 2 /odom, /cmd_vel, /reference; JSON telemetry)")
    parser.add_argument("--duration-s", type=float, default=None,
                        help="override simulation.duration_s of the file [s]")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def check_scenario_gains(spec, source) -> None:
    """The scenario's gains at its control period, with the rules the robot and the firmware apply (the
    sampled-law conditions, :func:`controller.gains.check_sampled`): a :class:`UserError` naming the gain
    and its range at that period, before anything runs."""
    from controller import GainError, make_controller

    try:
        make_controller(spec.controller_id, spec.gains, spec.variant, spec.nominal_params, spec.control_dt_s,
                        spec.controller_torque_limit_nm)
    except GainError as exc:
        raise UserError(f"{source}: {exc}") from None


def run(args: argparse.Namespace) -> int:
    from abhsmc.commands._output import ensure_output_file
    from study.scenario import load_scenario

    cfg = load_scenario(args.scenario)
    if args.duration_s is not None:
        if not (math.isfinite(args.duration_s) and 0 < args.duration_s <= 3600):
            raise UserError(f"--duration-s must be in (0, 3600] seconds, got {args.duration_s}")
        from pydantic import ValidationError

        from study.scenario import SimulationConfig

        try:  # validated again with the new length (its plant steps are bounded)
            sim = SimulationConfig.model_validate({**cfg.simulation.model_dump(), "duration_s": args.duration_s})
        except ValidationError as exc:
            raise UserError(f"--duration-s {args.duration_s:g}: "
                            + "; ".join(e["msg"].removeprefix("Value error, ") for e in exc.errors())) from None
        cfg = cfg.model_copy(update={"simulation": sim})
    for opt, p, eg in (("--out", args.out, "metrics.json"), ("--trace", args.trace, "trace.csv"),
                       ("--figure", args.figure, "run.html"), ("--mat", args.mat, "trace.mat"),
                       ("--mcap", args.mcap, "run.mcap")):
        if p is not None and p.is_dir():
            raise UserError(f"{opt} {p} is a directory; give a file path such as {p / eg}")
        if p is not None:
            ensure_output_file(p, opt)  # before the run: an unwritable path fails at once
    if args.mcap is not None and args.mcap.suffix != ".mcap":
        raise UserError(f"--mcap {args.mcap}: give a file name ending in .mcap")
    import time

    started_s = time.time()
    from study.progress import tqdm_progress
    from study.runspec import run_scenario, scenario_spec, write_trace_csv

    spec = scenario_spec(cfg)  # every field checked before any simulation starts
    check_scenario_gains(spec, args.scenario)
    with tqdm_progress(cfg.name, disable=args.quiet) as progress:
        record, result = run_scenario(cfg, progress=progress, source=str(args.scenario), spec=spec,
                                      with_result=True)
    # files first, then the summary line: a closed stdout must not lose the results
    written = []
    if args.out is not None:
        args.out.write_text(json.dumps(record, indent=1, allow_nan=False) + "\n", encoding="utf-8")
        written.append(args.out)
    if args.trace is not None:
        write_trace_csv(result, args.trace)
        written.append(args.trace)
    if args.mat is not None:
        from study.result import write_trace_mat

        write_trace_mat(result, args.mat)
        written.append(args.mat)
    if args.mcap is not None:
        from abhsmc.commands.export import write_run_mcap

        write_run_mcap(result, args.mcap, started_s, cfg.name)
        written.append(args.mcap)
    if args.figure is not None:
        from study.figures import write_html
        from study.result import run_figure

        write_html(run_figure(result.t_s, result.state, result.reference, result.torque, title=cfg.name), args.figure)
        written.append(args.figure)
    shown = {k: record[k] for k in ("settling_time_s", "iae_position_m_s", "final_position_error_m",
                                    "peak_torque_nm", "diverged")}
    if record["diverged"]:
        shown["diverged_at_s"] = record.get("diverged_at_s")
    print(f"{cfg.name}: " + ", ".join(f"{k}={v if not isinstance(v, float) else f'{v:.4g}'}"
                                       for k, v in shown.items()))
    for p in written:
        print(f"wrote {p}")
    return 0
