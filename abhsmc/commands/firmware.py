"""``abhsmc firmware build`` and ``abhsmc firmware pil SCENARIO.yaml --out DIR``: the Mega 2560 firmware."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from abhsmc.errors import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="firmware_command", metavar="ACTION")
    b = sub.add_parser("build", help="build the Mega 2560 firmware and the simavr runner",
                       description="build the Mega 2560 firmware (avr-gcc) and the simavr runner (gcc, libsimavr)")
    b.add_argument("--build-dir", type=Path, default=None, help="where the products go (default firmware/build)")
    b.add_argument("--neurons", type=int, default=None, help="RBF neurons the firmware has room for (default 30)")
    p = sub.add_parser("pil", help="run a scenario with the law on the simulated ATmega2560",
                       description="run a scenario with the plant in Python and the law on the simulated "
                                   "ATmega2560 at the scenario's simulation.control_dt_s; writes DIR/pil.json and "
                                   "DIR/pil.html")
    p.add_argument("scenario", type=Path, help="scenario YAML file (see examples/scenarios/)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--build-dir", type=Path, default=None, help="firmware build directory (default firmware/build)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from pil.build import DEFAULT_BUILD_DIR, DEFAULT_NEURONS, BuildError

    if getattr(args, "firmware_command", None) is None:
        raise UserError("say what to do: abhsmc firmware build, or abhsmc firmware pil SCENARIO.yaml --out DIR")
    build_dir = args.build_dir or DEFAULT_BUILD_DIR
    if args.firmware_command == "build":
        from pil.build import build

        neurons = DEFAULT_NEURONS if args.neurons is None else args.neurons
        try:
            p = build(build_dir, neurons, progress=lambda m: print(m, flush=True))
        except BuildError as exc:
            raise UserError(str(exc), exit_code=1) from None
        print(f"built {p.elf}, {p.hex} and {p.runner}")
        return 0
    return _pil(args, build_dir)


def _pil(args: argparse.Namespace, build_dir: Path) -> int:
    from pil.build import BuildError
    from pil.chip import ChipError
    from pil.loop import PilError
    from pil.report import pil_record
    from study.figures import write_html
    from study.runspec import scenario_spec
    from study.scenario import load_scenario

    cfg = load_scenario(args.scenario)
    spec = scenario_spec(cfg)
    out = args.out
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; give a directory (pil.json and pil.html are written into it)")
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    with tqdm(desc=f"{cfg.name} in the loop", unit="step", total=spec.n_ctrl, file=sys.stderr,
              disable=args.quiet, dynamic_ncols=True) as bar:
        try:
            rec, fig = pil_record(cfg, spec, build_dir, progress=lambda n, _total: bar.update(n),
                                  say=None if args.quiet else (lambda m: bar.write(m)))
        except BuildError as exc:
            raise UserError(str(exc), exit_code=1) from None
        except (PilError, ChipError) as exc:
            raise UserError(f"{cfg.name}: {exc}", exit_code=1) from None
    (out / "pil.json").write_text(json.dumps(rec, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    write_html(fig, out / "pil.html")
    print(f"{cfg.name}: {rec['controller']} on the simulated {rec['mcu']} at {rec['control_dt_s'] * 1e3:g} ms: "
          f"step {rec['step_us_max'] / 1e3:.3f} ms max (load {rec['load_max']:.2f}), final error "
          f"{rec['final_position_error_m']:.3g} m (Python {rec['python_final_position_error_m']:.3g} m, "
          f"{rec['final_position_difference_m'] * 1e3:.3g} mm apart), torques within {rec['max_torque_diff_nm']:.2g} "
          f"N m, {rec['frames_bad']} bad frames")
    print(f"wrote {out / 'pil.json'}")
    print(f"wrote {out / 'pil.html'}")
    return 0
