"""``abhsmc firmware build`` and ``abhsmc firmware pil SCENARIO.yaml|WORLD.yaml --out DIR``: the Mega 2560
firmware; a world file (one with ``map:``) runs the navigation stack on the host and the law on the chip."""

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
    p.add_argument("scenario", type=Path, help="scenario YAML file (see examples/scenarios/), or a world YAML file "
                                               "(examples/worlds/): A*/TEB on the host, the law on the chip")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--build-dir", type=Path, default=None, help="firmware build directory (default firmware/build)")
    p.add_argument("--control-dt", type=float, default=None,
                   help="world files: the firmware's control period [s] (default 0.016)")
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
    from abhsmc.commands.run import check_scenario_gains
    from controller import GainError
    from pil.build import BuildError
    from pil.chip import ChipError
    from pil.loop import PilError
    from pil.report import pil_record
    from study.figures import write_html
    from study.runspec import scenario_spec
    from study.scenario import load_scenario

    if _is_world(args.scenario):
        return _pil_world(args, build_dir)
    cfg = load_scenario(args.scenario)
    spec = scenario_spec(cfg)
    check_scenario_gains(spec, args.scenario)  # the gains at the scenario's period, before the firmware is built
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
        except GainError as exc:  # the scenario's gains at its control period: an input to correct
            raise UserError(f"{args.scenario}: {exc}") from None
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


def _is_world(path: Path) -> bool:
    """A world file names a map; a scenario file does not."""
    import yaml

    try:
        doc = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return False  # load_scenario says what is wrong
    return isinstance(doc, dict) and "map" in doc


def _pil_world(args: argparse.Namespace, build_dir: Path) -> int:
    """A navigation world in the loop (:mod:`pil.navloop`): the world's goal with the law on the chip."""
    import math

    from common.jsonsafe import json_safe
    from controller import GainError
    from controller.kernel_abi import G_N_NEURONS
    from nav.metrics import compute_metrics
    from nav.navsim import NavSimulation
    from nav.world import load_world
    from pil.build import BuildError
    from pil.chip import ChipError
    from pil.loop import PilError
    from pil.navloop import NAV_PERIOD_S, delayed_plant_advance, run_world_on_chip, world_at_period

    P = NAV_PERIOD_S if args.control_dt is None else float(args.control_dt)
    if not (math.isfinite(P) and 0.001 <= P <= 0.032) or abs(round(P * 1e3) - P * 1e3) > 1e-9:
        raise UserError(f"--control-dt {args.control_dt}: give a whole number of milliseconds from 0.001 to 0.032 s "
                        "(the firmware's timer)")
    try:
        world = world_at_period(load_world(args.scenario), P)
    except (OSError, ValueError) as exc:
        raise UserError(f"{args.scenario}: {exc}") from None
    if world.goal is None:
        raise UserError(f"{args.scenario}: the world has no goal; add 'goal: [x, y, theta]'")

    class ChipNavSimulation(NavSimulation):
        """The navigation simulation whose torques act after the chip's computing time."""

        delay_of = staticmethod(lambda: 0.0)

        def _plant_advance(self, x, torque):
            return delayed_plant_advance(self, x, torque, self.delay_of())

    def make_sim():
        return ChipNavSimulation(world, controller_id=world.controller)

    def summarize(sim) -> dict:
        state = str(sim.navigator.state)
        m = compute_metrics(sim, state not in ("goal_reached", "failed"))
        return {"goal_reached": bool(m.get("reached_goal")), "nav_state": state, "time_s": float(sim.t_s),
                "final_goal_distance_m": m.get("final_goal_distance_m"), "metrics": m}

    try:
        probe = make_sim()
    except GainError as exc:  # the law's gains at the firmware's period
        raise UserError(f"{args.scenario} at --control-dt {P:g} s: {exc}") from None
    n = int(probe._controller.gains.to_array("corrected")[G_N_NEURONS]) if probe.controller_id != "bhsmc" else 0
    out = args.out
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out} is a file; give a directory (pil_nav.json is written into it)")
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    with tqdm(desc=f"{world.name} in the loop", unit="step", total=int(round(world.max_time_s / P)),
              file=sys.stderr, disable=args.quiet, dynamic_ncols=True) as bar:
        try:
            rec = run_world_on_chip(make_sim, summarize, n, world.max_time_s, build_dir, P,
                                    progress=lambda k, _total: bar.update(k))
        except BuildError as exc:
            raise UserError(str(exc), exit_code=1) from None
        except (PilError, ChipError) as exc:
            raise UserError(f"{world.name}: {exc}", exit_code=1) from None
    rec = json_safe({"world": world.name, **rec})
    (out / "pil_nav.json").write_text(json.dumps(rec, indent=1, allow_nan=False, default=str) + "\n",
                                      encoding="utf-8")
    print(f"{world.name}: {rec['controller']} on the simulated {rec['mcu']} at {P * 1e3:g} ms: "
          f"{'goal reached' if rec['goal_reached'] else 'goal NOT reached (' + rec['nav_state'] + ')'} at "
          f"{rec['time_s']:.2f} s, {rec['final_goal_distance_m']:.3f} m from it; step {rec['step_us_max'] / 1e3:.3f} ms "
          f"max (load {rec['load_max']:.2f}), torques {rec['torque_delay_us_max'] / 1e3:.2f} ms after the tick at most; "
          f"Python law in the same loop: {'goal reached' if rec['python_goal_reached'] else rec['python_nav_state']} "
          f"at {rec['python_time_s']:.2f} s")
    print(f"wrote {out / 'pil_nav.json'}")
    return 0 if rec["goal_reached"] else 1
