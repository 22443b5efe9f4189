"""Randomised robustness study of the controllers (``abhsmc montecarlo``).

What is drawn, which controllers and references run, and what counts as success are one
:class:`MonteCarloSpec` (a YAML file given with ``--spec``, or the command's options).  By default each of
``runs`` samples draws, from its own generator ``numpy.random.default_rng([seed, i])``, in this order:

* the robot's true mass ``m ~ U(8, 30)`` kg (the controllers keep the nominal 10 kg; J scales with m,
  see :meth:`sim.dynamics.RobotParams.with_mass`);
* a disturbance amplitude scale ``a ~ U(0, 2)`` multiplying the engine's default wheel-torque
  disturbance amplitude (so a = 1 is the paper-study disturbance);
* an initial offset from the reference start pose: ``dx, dy ~ U(-0.3, 0.3)`` m,
  ``dtheta ~ U(-pi/6, pi/6)`` rad, at rest;
* the seed of the run's disturbance and sensor noise; then, if it is not a fixed value, a scale of the
  sensor noise (realistic mode);
* then, each only if it is not a fixed value (default 1: nothing is drawn, so older specs draw the same
  samples), scales of the true viscous and Coulomb wheel friction (realistic mode) and of the true wheel
  radius (the controllers keep the nominal robot's).

Every sample is run with each controller on each reference (paired comparison: the same robot,
disturbance realisation and start for all), in engine batches, in process or in chunks on a Dask cluster
(the records are the same).

**Success** of a run: not diverged, and the position error norm stays below ``success.tol_m`` (1 cm) over
the final ``success.window_s`` (10 s, at most half the run).  The window spans a whole period of the
paper's sinusoid (10 s; its periodic residual has period 5 s), so a periodic residual is judged by its
peak, not by the phase the run happens to end in.  The summary reports, per controller (and reference),
the success rate with its 95 % Wilson interval, the number of diverged runs, percentiles (p50, p90, p99)
of the final-window maximum position error, the IAE and the settling time, each with the number of runs
it is over, and per mass bin the counts, rates and intervals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from common.config import (
    ConfigError,
    Count,
    NonNegativeNumber,
    Number,
    PositiveNumber,
    StrictModel,
    parse,
    problems,
    report,
)
from common.hints import did_you_mean
from controller.registry import PAPER_CONTROLLER_IDS
from sim.world import ControllerId
from study import runspec
from study.metrics import percentiles, run_metrics
from study.scenario import TrajectoryConfig

MASS_RANGE_KG = (8.0, 30.0)
DISTURBANCE_SCALE_RANGE = (0.0, 2.0)
OFFSET_XY_M = 0.3
OFFSET_THETA_RAD = math.pi / 6
SUCCESS_TOL_M = 0.01
SUCCESS_WINDOW_S = 10.0
CONTROLLERS = PAPER_CONTROLLER_IDS
#: samples per engine call (x controllers x references): bounds the memory of the recorded signals
BATCH_SAMPLES = 200
#: edges [kg] of the mass bins of the success breakdown
MASS_BINS_KG = (8.0, 12.0, 18.0, 24.0, 30.0)
#: normal quantile of the two-sided 95 % intervals
Z95 = 1.959963984540054
#: the references a spec may name by a bare word (any other kind is written as a section)
NamedReference = Literal["line", "sine", "lemniscate"]


class MonteCarloSpecError(ConfigError):
    """A Monte Carlo spec that cannot be used; the message names the field and how to fix it."""


class Distribution(StrictModel):
    """One drawn quantity: ``uniform: [lo, hi]``, ``normal: [mean, std]`` (with ``truncated: [lo, hi]``:
    drawn again until inside) or a fixed ``value``."""

    uniform: tuple[Number, Number] | None = None
    normal: tuple[Number, NonNegativeNumber] | None = None
    truncated: tuple[Number, Number] | None = None
    value: Number | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> Distribution:
        given = [k for k in ("uniform", "normal", "value") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of uniform: [lo, hi], normal: [mean, std] or value: v")
        if self.uniform is not None and self.uniform[0] > self.uniform[1]:
            raise ValueError(f"uniform: [lo, hi] needs lo <= hi, got {list(self.uniform)}")
        if self.truncated is not None:
            lo, hi = self.truncated
            if self.normal is None:
                raise ValueError("truncated: [lo, hi] applies to a normal distribution only")
            if not lo < hi or not lo <= self.normal[0] <= hi:
                raise ValueError(f"truncated: [lo, hi] needs lo < hi around the mean {self.normal[0]:g}, got [{lo:g}, {hi:g}]")
        return self

    def support(self) -> tuple[float, float]:
        """The smallest and largest value a draw can take."""
        if self.value is not None:
            return float(self.value), float(self.value)
        if self.uniform is not None:
            return float(self.uniform[0]), float(self.uniform[1])
        if self.truncated is not None:
            return float(self.truncated[0]), float(self.truncated[1])
        if self.normal[1] == 0:
            return float(self.normal[0]), float(self.normal[0])
        return -math.inf, math.inf

    def draw(self, rng: np.random.Generator) -> float:
        """One value (a fixed value draws nothing from ``rng``)."""
        if self.value is not None:
            return float(self.value)
        if self.uniform is not None:
            return float(rng.uniform(*self.uniform))
        v = float(rng.normal(*self.normal))
        if self.truncated is not None:
            lo, hi = self.truncated
            while not lo <= v <= hi:  # rejection: the mean lies inside, so this ends
                v = float(rng.normal(*self.normal))
        return v


#: admissible range of each drawn quantity that has one: (lower bound, bound excluded, what it is)
ADMISSIBLE: dict[str, tuple[float, bool, str]] = {
    "mass_kg": (0.0, True, "a mass in kg"),
    "disturbance_scale": (0.0, False, "a factor on the disturbance amplitudes"),
    "noise_scale": (0.0, False, "a factor on the sensor-noise standard deviations"),
}


class Distributions(StrictModel):
    """What each sample draws (in this order); defaults are the module docstring's."""

    mass_kg: Distribution = Distribution(uniform=MASS_RANGE_KG)
    disturbance_scale: Distribution = Distribution(uniform=DISTURBANCE_SCALE_RANGE)
    dx_m: Distribution = Distribution(uniform=(-OFFSET_XY_M, OFFSET_XY_M))
    dy_m: Distribution = Distribution(uniform=(-OFFSET_XY_M, OFFSET_XY_M))
    dtheta_rad: Distribution = Distribution(uniform=(-OFFSET_THETA_RAD, OFFSET_THETA_RAD))
    noise_scale: Distribution = Distribution(value=1.0)
    viscous_scale: Distribution = Distribution(value=1.0)
    coulomb_scale: Distribution = Distribution(value=1.0)
    wheel_radius_scale: Distribution = Distribution(value=1.0)

    @model_validator(mode="after")
    def _support_admissible(self) -> Distributions:
        bad = [p for key in ADMISSIBLE if (p := support_problem(key, getattr(self, key))) is not None]
        if bad:
            raise ValueError("; ".join(bad))
        return self


def support_problem(key: str, d: Distribution) -> str | None:
    """Why the draws of ``d`` for ``key`` can leave the key's admissible range (:data:`ADMISSIBLE`), or None."""
    if key not in ADMISSIBLE:
        return None
    lo, lo_open, what = ADMISSIBLE[key]
    op = ">" if lo_open else ">="
    low = d.support()[0]
    if low == -math.inf:
        return (f"distributions.{key}: a normal distribution draws any value, but {key} must be {op} {lo:g} "
                f"({what}); declare it truncated (truncated: [lo, hi] with lo {op} {lo:g}) or give uniform: [lo, hi]")
    if low < lo or (lo_open and low == lo):
        return f"distributions.{key}: draws down to {low:g}, outside the admissible range {key} {op} {lo:g} ({what})"
    return None


class McController(StrictModel):
    """A controller of the study: its id, gain overrides of Table 2 and the label of its records."""

    id: ControllerId
    gains: dict[str, Number | str] = Field(default_factory=dict)
    label: str | None = None

    @property
    def name(self) -> str:
        return self.label or self.id


class SuccessConfig(StrictModel):
    """Success: not diverged and the position error below ``tol_m`` [m] over the final ``window_s`` [s]."""

    tol_m: PositiveNumber = SUCCESS_TOL_M
    window_s: PositiveNumber = SUCCESS_WINDOW_S


class MonteCarloSpec(StrictModel):
    """The whole study (the ``--spec`` file)."""

    runs: Count = 1000
    seed: Count = 0
    duration_s: PositiveNumber = 20.0
    mode: Literal["paper", "realistic"] = "paper"
    variant: Literal["literal", "corrected"] = "corrected"
    controllers: list[ControllerId | McController] = Field(default_factory=lambda: list(CONTROLLERS))
    trajectories: list[NamedReference | TrajectoryConfig] = Field(
        default_factory=lambda: ["line"])
    distributions: Distributions = Field(default_factory=Distributions)
    success: SuccessConfig = Field(default_factory=SuccessConfig)
    mass_bins_kg: list[Number] = Field(default_factory=lambda: list(MASS_BINS_KG))
    #: label of the controller the others are compared with on the same samples (:func:`paired_summary`);
    #: None: no paired comparison
    paired_baseline: str | None = None

    @model_validator(mode="after")
    def _check(self) -> MonteCarloSpec:
        if self.duration_s > 3600:
            raise ValueError(f"duration_s must be in (0, 3600] seconds, got {self.duration_s}")
        if not self.controllers or not self.trajectories:
            raise ValueError("controllers and trajectories must each list at least one entry")
        names = [c if isinstance(c, str) else c.name for c in self.controllers]
        if len(set(names)) != len(names):
            raise ValueError(f"controllers: labels must differ, got {names}; give each a label")
        if self.paired_baseline is not None and self.paired_baseline not in names:
            raise ValueError(f"paired_baseline {self.paired_baseline!r} is not a controller label of the study; "
                             f"the labels are {names}")
        if len(self.mass_bins_kg) < 2 or any(b <= a for a, b in zip(self.mass_bins_kg, self.mass_bins_kg[1:],
                                                                       strict=False)):
            raise ValueError("mass_bins_kg must be at least 2 increasing edges [kg]")
        return self

    def controller_list(self) -> list[McController]:
        return [McController(id=c) if isinstance(c, str) else c for c in self.controllers]

    def trajectory_list(self) -> list[tuple[str, TrajectoryConfig]]:
        """(label, trajectory section) of each reference."""
        out = []
        for i, t in enumerate(self.trajectories):
            tc = TrajectoryConfig(kind=t) if isinstance(t, str) else t
            label = t if isinstance(t, str) else f"{tc.kind}" + (f"{i}" if len(self.trajectories) > 1 else "")
            out.append((label, tc))
        return out

    @property
    def window_s(self) -> float:
        """The success window actually used [s]: ``success.window_s``, at most half the run."""
        return min(self.success.window_s, 0.5 * self.duration_s)


def parse_spec(data: Any, source: str = "spec") -> MonteCarloSpec:
    """Validate a loaded YAML mapping into a :class:`MonteCarloSpec` (MonteCarloSpecError listing problems)."""
    from study.scenario import yaml12_numbers

    data = yaml12_numbers(data or {})
    if isinstance(data, dict):
        found, data = _name_or_section_items(data)
        value, more = problems(MonteCarloSpec, data)
        if found or more:
            raise MonteCarloSpecError(report(source, "Monte Carlo spec", found + more))
    spec = parse(MonteCarloSpec, data, MonteCarloSpecError, source, "Monte Carlo spec")
    if spec.runs < 1:
        raise MonteCarloSpecError(f"{source}: runs must be at least 1, got {spec.runs}")
    return spec


def _name_or_section_items(data: dict) -> tuple[list[str], dict]:
    """Check the items of ``trajectories`` and ``controllers`` (each a name or a section) one by one, so a
    problem is reported in the file's own keys (``trajectories[0].kind``) rather than as both branches of
    the union; returns the problems and a copy of ``data`` with each bad item replaced by a valid one."""
    from typing import get_args

    from study.scenario import TrajectoryKind

    names = {"trajectories": (tuple(get_args(NamedReference)), TrajectoryConfig, "line"),
             "controllers": (tuple(get_args(ControllerId)), McController, CONTROLLERS[0])}
    found: list[str] = []
    out = dict(data)
    dists = data.get("distributions")
    if isinstance(dists, dict):
        dists = dict(dists)
        for key, item in list(dists.items()):
            d, more = problems(Distribution, item, f"distributions.{key}") if isinstance(item, dict) else (None, [])
            why = support_problem(key, d) if d is not None else None
            if why is not None:
                found.append(why)
                del dists[key]  # reported here; the default stands in for the rest of the check
        out["distributions"] = dists
    for key, (choices, model, fallback) in names.items():
        items = data.get(key)
        if not isinstance(items, list):
            continue
        fixed = []
        for i, item in enumerate(items):
            where = f"{key}[{i}]"
            if isinstance(item, str):
                if item not in choices:
                    what = "reference" if key == "trajectories" else "controller id"
                    hint = (f"; other kinds ({', '.join(k for k in get_args(TrajectoryKind) if k not in choices)}) "
                            "are written as a section, e.g. {kind: circle}") if key == "trajectories" else ""
                    found.append(f"{where}: unknown {what} {item!r}{did_you_mean(item, choices)} "
                                 f"(choose one of {', '.join(choices)}){hint}")
                    item = fallback
            elif isinstance(item, dict):
                _, more = problems(model, item, where)
                if more:
                    found.extend(more)
                    item = fallback
            else:
                found.append(f"{where}: expected a name ({', '.join(choices)}) or a section (key: value lines), "
                             f"got {item!r}")
                item = fallback
            fixed.append(item)
        out[key] = fixed
    return found, out


def load_spec(path) -> MonteCarloSpec:
    """Read and validate a Monte Carlo spec YAML file."""
    from common.yamlio import read_yaml_file

    data = read_yaml_file(path, MonteCarloSpecError, "give the path of a Monte Carlo spec YAML")
    if not data:
        raise MonteCarloSpecError(f"{path}: the spec file is empty; write at least 'runs: 100'")
    return parse_spec(data, str(path))


@dataclass(frozen=True)
class Sample:
    """One random draw (shared by every controller and reference)."""

    index: int
    mass_kg: float
    disturbance_scale: float
    dx_m: float
    dy_m: float
    dtheta_rad: float
    seed: int
    noise_scale: float = 1.0
    viscous_scale: float = 1.0
    coulomb_scale: float = 1.0
    wheel_radius_scale: float = 1.0


def draw_samples(runs: int, seed: int, dist: Distributions | None = None) -> list[Sample]:
    """``runs`` independent samples; sample ``i`` depends only on ``(seed, i)``."""
    dist = dist or Distributions()
    out = []
    for i in range(runs):
        rng = np.random.default_rng([seed, i])
        m = dist.mass_kg.draw(rng)
        a = dist.disturbance_scale.draw(rng)
        dx = dist.dx_m.draw(rng)
        dy = dist.dy_m.draw(rng)
        dth = dist.dtheta_rad.draw(rng)
        run_seed = int(rng.integers(0, 2**31 - 1))
        ns = dist.noise_scale.draw(rng)
        vs = dist.viscous_scale.draw(rng)
        cs = dist.coulomb_scale.draw(rng)
        rs = dist.wheel_radius_scale.draw(rng)
        out.append(Sample(i, m, a, dx, dy, dth, run_seed, ns, vs, cs, rs))
    return out


def final_window_error_m(t_s: np.ndarray, state: np.ndarray, reference: np.ndarray,
                         window_s: float = SUCCESS_WINDOW_S) -> float:
    """Maximum position error norm [m] over the last ``window_s`` of a run (inf if non-finite)."""
    t = np.asarray(t_s, dtype=float)
    sel = t >= t[-1] - window_s - 1e-12
    e = np.hypot(state[sel, 0] - reference[sel, 0], state[sel, 1] - reference[sel, 1])
    return float(np.max(e)) if np.all(np.isfinite(e)) else math.inf


def is_success(diverged: bool, final_err_m: float, tol_m: float = SUCCESS_TOL_M) -> bool:
    """The success definition of the module docstring."""
    return (not diverged) and math.isfinite(final_err_m) and final_err_m < tol_m


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float | None, float | None]:
    """Wilson score interval of a binomial proportion (None, None for n = 0)."""
    if n == 0:
        return None, None
    p = successes / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def _sample_spec(spec: MonteCarloSpec, s: Sample, tc: TrajectoryConfig, traj, q0, c: McController):
    from sim.dynamics import RobotParams

    x0 = np.array([q0[0] + s.dx_m, q0[1] + s.dy_m, q0[2] + s.dtheta_rad, 0.0, 0.0])
    true_over: dict[str, Any] = {"m": s.mass_kg}
    base = RobotParams()
    if s.noise_scale != 1.0:
        true_over["noise_std"] = tuple(s.noise_scale * v for v in base.noise_std)
    if s.viscous_scale != 1.0:
        true_over["viscous_nm_s_rad"] = s.viscous_scale * base.viscous_nm_s_rad
    if s.coulomb_scale != 1.0:
        true_over["coulomb_nm"] = s.coulomb_scale * base.coulomb_nm
    if s.wheel_radius_scale != 1.0:
        true_over["wheel_radius_m"] = s.wheel_radius_scale * base.wheel_radius_m
    dt_c = runspec.default_control_dt_s(spec.mode)
    return runspec.make_spec(
        trajectory=traj, controller_id=c.id, variant=spec.variant, gains=runspec.make_gains(c.id, c.gains),
        true_overrides=true_over, nominal_overrides={}, mode=spec.mode,
        disturbance=s.disturbance_scale > 0, disturbance_params={"scale": s.disturbance_scale},
        x0=x0, duration_s=spec.duration_s, plant_dt_s=0.001, control_dt_s=dt_c, seed=s.seed,
        record_every=max(1, round(0.01 / dt_c)),
    )


def build_specs(samples: list[Sample], spec: MonteCarloSpec) -> list[tuple[Sample, str, str, Any]]:
    """(sample, reference label, controller label, RunSpec) for every sample, reference and controller."""
    refs = []
    for label, tc in spec.trajectory_list():
        traj = runspec.trajectory_from_config(tc, spec.duration_s)
        refs.append((label, tc, traj, runspec.reference_pose0(traj)))
    out = []
    for s in samples:
        for label, tc, traj, q0 in refs:
            for c in spec.controller_list():
                out.append((s, label, c.name, _sample_spec(spec, s, tc, traj, q0, c)))
    return out


def run_record(sample: Sample, trajectory: str, controller: str, result, spec: MonteCarloSpec) -> dict[str, Any]:
    """Per-run record: the sample, the reference, the controller, the study metrics and success."""
    m = run_metrics(result.t_s, result.state, result.reference, result.torque, result.diverged,
                    control=result.control, diverged_at_s=result.diverged_at_s, final_window_s=spec.window_s)
    fe = final_window_error_m(result.t_s, result.state, result.reference, spec.window_s)
    return {
        "sample": sample.index, "trajectory": trajectory, "controller": controller, "mass_kg": sample.mass_kg,
        "disturbance_scale": sample.disturbance_scale, "dx_m": sample.dx_m, "dy_m": sample.dy_m,
        "dtheta_rad": sample.dtheta_rad, "noise_scale": sample.noise_scale, "viscous_scale": sample.viscous_scale,
        "coulomb_scale": sample.coulomb_scale, "wheel_radius_scale": sample.wheel_radius_scale, "seed": sample.seed,
        "final_window_max_error_m": fe if math.isfinite(fe) else None,
        "success": is_success(m["diverged"], fe, spec.success.tol_m), **m,
    }


def run_samples(spec_data: dict, samples: list[Sample], progress=None) -> list[dict[str, Any]]:
    """Simulate ``samples`` under the spec (given as its JSON dump, so a Dask worker can take it) in
    batches of :data:`BATCH_SAMPLES`; the run records in order."""
    from sim.engine import simulate

    spec = MonteCarloSpec.model_validate(spec_data)
    records: list[dict[str, Any]] = []
    for a in range(0, len(samples), BATCH_SAMPLES):
        quads = build_specs(samples[a:a + BATCH_SAMPLES], spec)
        results = simulate([sp for *_, sp in quads], progress=progress)
        records.extend(run_record(s, t, c, r, spec) for (s, t, c, _), r in zip(quads, results, strict=True))
        del results
    return records


def run_montecarlo_spec(spec: MonteCarloSpec, progress=None, scheduler: str | None = None,
                        workers: int | None = None, chunk_samples: int | None = None) -> list[dict[str, Any]]:
    """Draw the samples, simulate every (sample, reference, controller), return the run records.

    In process the runs go to the engine in batches of :data:`BATCH_SAMPLES` samples: each batch's recorded
    signals (100 Hz) are reduced to metrics and dropped before the next, so memory stays bounded however
    many runs are asked for.  With ``scheduler`` (a Dask scheduler's address) or ``workers`` (a local Dask
    cluster) chunks of samples are simulated on the workers; the records are the same.  ``progress`` is a
    tqdm-like bar.
    """
    samples = draw_samples(spec.runs, spec.seed, spec.distributions)
    per_sample = len(spec.controllers) * len(spec.trajectories)
    data = spec.model_dump(mode="json")
    if scheduler is None and workers is None:
        if progress is not None:
            n_ctrl = int(round(spec.duration_s / runspec.default_control_dt_s(spec.mode)))
            progress.total = len(samples) * per_sample * n_ctrl
            progress.refresh()

        def advance(n_steps: int, _total: int) -> None:
            if progress is not None:
                progress.update(n_steps)

        return run_samples(data, samples, advance)
    from distributed import as_completed

    from study.sweep import close_client, dask_client

    client = dask_client(scheduler, workers)
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        size = chunk_samples or max(1, min(BATCH_SAMPLES, math.ceil(len(samples) / (4 * n_workers))))
        chunks = [samples[a:a + size] for a in range(0, len(samples), size)]
        if progress is not None:
            progress.total = len(samples) * per_sample
            progress.unit = "run"
            progress.refresh()
        futures = [client.submit(run_samples, data, ch, pure=False) for ch in chunks]
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[list | None] = [None] * len(chunks)
        for fut in as_completed(futures):
            i = index[fut.key]
            out[i] = fut.result()
            if progress is not None:
                progress.update(len(chunks[i]) * per_sample)
    finally:
        close_client(client)
    return [r for ch in out for r in ch]  # type: ignore[union-attr]


def _bins(edges) -> list[tuple[float, float, str]]:
    return [(lo, hi, f"{lo:g}-{hi:g}") for lo, hi in zip(edges[:-1], edges[1:], strict=True)]


def _by_mass(recs: list[dict[str, Any]], edges) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for lo, hi, key in _bins(edges):
        sel = [r for r in recs if lo <= r["mass_kg"] < hi or (hi == edges[-1] and r["mass_kg"] == hi)]
        k = sum(bool(r["success"]) for r in sel)
        ci = wilson_interval(k, len(sel))
        out[key] = {"n": len(sel), "successes": k, "rate": k / len(sel) if sel else None, "ci95": list(ci)}
    return out


def summarize(records: list[dict[str, Any]], controllers=None, mass_bins_kg=MASS_BINS_KG) -> dict[str, Any]:
    """Per controller (``reference/controller`` when several references ran): success rate with its 95 %
    Wilson interval, diverged count, percentiles with their counts, and the success per mass bin."""
    refs = list(dict.fromkeys(r.get("trajectory", "") for r in records))
    names = list(controllers) if controllers is not None else list(dict.fromkeys(r["controller"] for r in records))
    out: dict[str, Any] = {}
    for ref in refs:
        for c in names:
            recs = [r for r in records if r["controller"] == c and r.get("trajectory", "") == ref]
            if not recs:
                continue
            n = len(recs)
            k = sum(bool(r["success"]) for r in recs)
            by = _by_mass(recs, mass_bins_kg)
            out[c if len(refs) == 1 else f"{ref}/{c}"] = {
                "runs": n,
                "success_rate": k / n,
                "success_ci95": list(wilson_interval(k, n)),
                "diverged": sum(bool(r["diverged"]) for r in recs),
                "final_window_max_error_m": percentiles([r["final_window_max_error_m"] for r in recs]),
                "iae_position_m_s": percentiles([r["iae_position_m_s"] for r in recs]),
                "settling_time_s": percentiles([r["settling_time_s"] for r in recs]),
                "final_window_rms_m": percentiles([r.get("final_window_rms_m") for r in recs]),
                "control_effort": percentiles([r.get("control_effort") for r in recs]),
                "torque_total_variation_nm_s": percentiles([r.get("torque_total_variation_nm_s") for r in recs]),
                "success_rate_by_mass_kg": {b: v["rate"] for b, v in by.items()},
                "success_by_mass_kg": by,
            }
    return out


def summary_table(summary: dict[str, Any]) -> str:
    """The summary as Markdown tables (printed to stdout): each percentile column group says how many runs
    it is over (``n``: the runs with a finite value); success per mass bin with counts and intervals."""
    from study.tables import fmt, markdown_table

    def pct(v):
        return fmt(None if v is None else 100 * v, "{:.1f}")

    header = ["controller", "runs", "success [95 % CI]", "diverged", "final-window err p50 [m]", "p90 [m]",
              "p99 [m]", "n", "IAE p50 [m·s]", "IAE p90", "n", "settling p50 [s]", "settling p90 [s]", "n"]
    rows = []
    for c, s in summary.items():
        fe, iae, st = s["final_window_max_error_m"], s["iae_position_m_s"], s["settling_time_s"]
        ci = s.get("success_ci95") or [None, None]
        rows.append([c, str(s["runs"]), f"{100 * s['success_rate']:.1f} % [{pct(ci[0])}, {pct(ci[1])}]",
                     str(s["diverged"]),
                     fmt(fe["p50"], "{:.2e}"), fmt(fe["p90"], "{:.2e}"), fmt(fe["p99"], "{:.2e}"), str(fe["n"]),
                     fmt(iae["p50"], "{:.3f}"), fmt(iae["p90"], "{:.3f}"), str(iae["n"]),
                     fmt(st["p50"], "{:.2f}"), fmt(st["p90"], "{:.2f}"), str(st["n"])])
    table = markdown_table(rows, header)
    first = next(iter(summary.values()), None)
    if first is None:
        return table
    bins = list(first["success_rate_by_mass_kg"])
    rows2 = []
    for c, s in summary.items():
        row = [c]
        for b in bins:
            v = (s.get("success_by_mass_kg") or {}).get(b)
            if v is None:
                r = s["success_rate_by_mass_kg"][b]
                row.append(fmt(None if r is None else 100 * r, "{:.1f} %"))
            elif v["n"] == 0:
                row.append("–")
            else:
                row.append(f"{v['successes']}/{v['n']} = {100 * v['rate']:.1f} % "
                           f"[{pct(v['ci95'][0])}, {pct(v['ci95'][1])}]")
        rows2.append(row)
    return (table + "\n\nsuccess by true mass [kg] (successes/runs, rate [95 % Wilson interval, %]):\n\n"
            + markdown_table(rows2, ["controller"] + bins))


def paired_ratio(records: list[dict[str, Any]], controller: str, baseline: str, key: str, trajectory=None,
                 q: float = 50.0, n_boot: int = 2000, seed: int = 0) -> dict[str, Any]:
    """The paired ratio of ``key`` of ``controller`` to ``baseline`` on the same samples: the ``q``-th
    percentile of ``value(controller) / value(baseline)`` over the samples where both are finite and the
    baseline's is > 0, with a 95 % percentile-bootstrap interval (``n_boot`` resamples of the samples,
    generator ``default_rng(seed)``); ``n`` = the number of samples. A diverged run has no value, so its
    sample is left out (the success rates count it).
    """
    def by_sample(name):
        return {r["sample"]: r.get(key) for r in records if r["controller"] == name
                and (trajectory is None or r.get("trajectory") == trajectory)}

    a, b = by_sample(controller), by_sample(baseline)
    ratios = np.array([a[s] / b[s] for s in a if s in b and a[s] is not None and b[s] is not None
                       and math.isfinite(a[s]) and math.isfinite(b[s]) and b[s] > 0], dtype=float)
    if ratios.size == 0:
        return {"n": 0, "ratio": None, "ci95": [None, None]}
    rng = np.random.default_rng(seed)
    boot = np.percentile(ratios[rng.integers(0, ratios.size, (n_boot, ratios.size))], q, axis=1)
    return {"n": int(ratios.size), "ratio": float(np.percentile(ratios, q)),
            "ci95": [float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5))]}


#: the per-run keys of the paired comparison, with their table headings
PAIRED_KEYS = (("final_window_rms_m", "final-window RMS"), ("control_effort", "effort"),
               ("torque_total_variation_nm_s", "torque variation"))


def paired_summary(records: list[dict[str, Any]], baseline: str, controllers=None, seed: int = 0) -> dict[str, Any]:
    """Per reference and controller: success with its interval, percentiles of ``final_window_rms_m``,
    settling, effort and torque variation, and the paired median ratios (:func:`paired_ratio`) of
    :data:`PAIRED_KEYS` to ``baseline`` on the same samples."""
    refs = list(dict.fromkeys(r.get("trajectory", "") for r in records))
    names = list(controllers) if controllers is not None else list(dict.fromkeys(r["controller"] for r in records))
    out: dict[str, Any] = {}
    for ref in refs:
        block: dict[str, Any] = {}
        for c in names:
            recs = [r for r in records if r["controller"] == c and r.get("trajectory", "") == ref]
            if not recs:
                continue
            k = sum(bool(r["success"]) for r in recs)
            row = {"runs": len(recs), "success_rate": k / len(recs), "success_ci95": list(wilson_interval(k, len(recs))),
                   "diverged": sum(bool(r["diverged"]) for r in recs)}
            for key in ("final_window_rms_m", "settling_time_s", "control_effort", "torque_total_variation_nm_s"):
                row[key] = percentiles([r.get(key) for r in recs], (10.0, 50.0, 90.0))
            row["paired_median_ratio"] = {key: paired_ratio(records, c, baseline, key, ref, seed=seed)
                                          for key, _ in PAIRED_KEYS}
            block[c] = row
        out[ref] = block
    return out


def paired_table(paired: dict[str, Any], baseline: str) -> str:
    """:func:`paired_summary` as one Markdown table per reference."""
    from study.tables import fmt, markdown_table

    def pct(v):
        return fmt(None if v is None else 100 * v, "{:.1f}")

    def ratio(d):
        if d["ratio"] is None:
            return "–"
        return f"{d['ratio']:.2f} [{d['ci95'][0]:.2f}, {d['ci95'][1]:.2f}]"

    parts = []
    header = ["controller", "success [95 % CI]", "div.", "final-window RMS p10 / p50 / p90 [mm]",
              f"RMS ratio to {baseline} (paired median [95 % CI])", "settling p50 / p90 [s]",
              "effort p50 [N²m²s]", "effort ratio", "torque variation p50 [N·m/s]", "variation ratio"]
    for ref, block in paired.items():
        rows = []
        for c, r in block.items():
            fw, st, ef, tv = (r[k] for k in ("final_window_rms_m", "settling_time_s", "control_effort",
                                             "torque_total_variation_nm_s"))
            pr = r["paired_median_ratio"]
            mm = "/".join(fmt(None if fw[q] is None else 1e3 * fw[q], "{:.2f}") for q in ("p10", "p50", "p90"))
            rows.append([c, f"{100 * r['success_rate']:.1f} % [{pct(r['success_ci95'][0])}, {pct(r['success_ci95'][1])}]",
                         str(r["diverged"]), mm, ratio(pr["final_window_rms_m"]),
                         f"{fmt(st['p50'], '{:.2f}')} / {fmt(st['p90'], '{:.2f}')} (n = {st['n']})",
                         fmt(ef["p50"], "{:.1f}"), ratio(pr["control_effort"]), fmt(tv["p50"], "{:.1f}"),
                         ratio(pr["torque_total_variation_nm_s"])])
        parts.append(f"**{ref}**\n\n" + markdown_table(rows, header))
    return "\n\n".join(parts)
