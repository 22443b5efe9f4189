"""Parameter sweeps over the keys of a scenario file (``abhsmc sweep``, :func:`abhsmc.sweep`).

A sweep is a scenario mapping and, for some dotted key paths (``controller.gains.k2``,
``plant.true_params.mass_kg``, ``trajectory.params.a``), lists of values.  Every combination of the
grid (the Cartesian product, the first key varying slowest) is the scenario with those keys set; each
is validated like a file (unknown keys with a "did you mean" hint, bounds, the step bounds), then all
runs go through the engine in one batch.  A record per combination holds ``params`` (path -> value) and
every field of the ``abhsmc run`` record but the parsed scenario.

The runs may instead be sent in chunks to a Dask distributed cluster (:func:`run_sweep` with
``scheduler`` or ``workers``); each chunk is simulated as one engine batch on a worker, and as every
run of a batch is independent of the others, the records are the same as in one process.
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from common.yamlio import safe_load_unique
from study.scenario import ScenarioError, scenario_from_data, yaml12_numbers

#: fields of a sweep record that are not written to the CSV (not scalars)
_NOT_IN_CSV = ("params", "config", "source", "provenance")


def parse_set_option(text: str) -> tuple[str, list[Any]]:
    """``"controller.gains.k2=10,25,50"`` -> ``("controller.gains.k2", [10, 25, 50])``.

    Values are read as YAML scalars (numbers, ``true``/``false``, text; ``5e1`` is a number).

    Raises
    ------
    ScenarioError
        If there is no ``=``, the path is empty or a value is missing.
    """
    import yaml

    path, sep, values = text.partition("=")
    path = path.strip()
    if not sep or not path or not values.strip():
        raise ScenarioError(f"--set {text!r}: write PATH=v1,v2,... with the dotted path of a scenario key, "
                            "e.g. --set controller.gains.k2=10,25,50")
    out = []
    for i, v in enumerate(values.split(",")):
        v = v.strip()
        if not v:
            raise ScenarioError(f"--set {text!r}: value {i + 1} is empty; separate values by single commas")
        try:
            out.append(yaml12_numbers(safe_load_unique(v)))
        except yaml.YAMLError:
            out.append(v)
    return path, out


def set_path(data: dict, path: str, value: Any) -> dict:
    """A copy of the scenario mapping ``data`` with the dotted key ``path`` set to ``value`` (missing
    sections are created; a key that does not belong there is refused when the result is parsed)."""
    out = copy.deepcopy(data) if data is not None else {}
    node = out
    keys = path.split(".")
    for i, k in enumerate(keys[:-1]):
        nxt = node.get(k)
        if nxt is None:
            nxt = node[k] = {}
        if not isinstance(nxt, dict):
            raise ScenarioError(f"--set {path}: {'.'.join(keys[: i + 1])} is {nxt!r}, not a section with keys")
        node = nxt
    node[keys[-1]] = value
    return out


def grid(sets: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """The combinations of ``sets`` (path -> values), the first path varying slowest."""
    if not sets:
        raise ScenarioError("a sweep needs at least one key with values (--set PATH=v1,v2,...)")
    for path, vals in sets.items():
        if isinstance(vals, str | bytes) or not isinstance(vals, Sequence) or len(vals) == 0:
            raise ScenarioError(f"sweep key {path!r}: give a non-empty list of values, got {vals!r}")
    keys = list(sets)
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(sets[k] for k in keys))]


def build_runs(data: dict, sets: Mapping[str, Sequence[Any]], source: str = "sweep", base_dir=None) -> list[tuple]:
    """``(params, cfg, spec)`` of every combination, all validated before any simulation starts.

    Raises
    ------
    ScenarioError
        Naming the combination whose scenario is invalid.
    """
    from study.runspec import scenario_spec

    out = []
    for params in grid(sets):
        d = data
        for path, v in params.items():
            d = set_path(d, path, v)
        where = ", ".join(f"{k}={v}" for k, v in params.items())
        try:
            cfg = scenario_from_data(d, source=f"{source} [{where}]", base_dir=base_dir)
            spec = scenario_spec(cfg)
        except ScenarioError as exc:
            raise ScenarioError(f"sweep combination {where}: {exc}") from None
        out.append((params, cfg, spec))
    return out


def _records(runs: list[tuple], results: list, source: str) -> list[dict[str, Any]]:
    from study.runspec import scenario_record

    recs = []
    for (params, cfg, spec), res in zip(runs, results, strict=True):
        rec = scenario_record(cfg, spec, res, source)
        rec.pop("config", None)
        recs.append({"params": dict(params), **rec})
    return recs


def run_chunk(data: dict, params_list: list[dict[str, Any]], source: str, base_dir) -> list[dict[str, Any]]:
    """Simulate the combinations ``params_list`` of the scenario ``data`` as one engine batch (what a Dask
    worker runs); returns their records in order."""
    from sim.engine import simulate

    runs = []
    for params in params_list:
        runs.extend(build_runs(data, {k: [v] for k, v in params.items()}, source, base_dir))
    return _records(runs, simulate([sp for _, _, sp in runs]), source)


def run_sweep(data: dict, sets: Mapping[str, Sequence[Any]], source: str = "sweep", base_dir=None,
              progress: object | Callable | None = None, scheduler: str | None = None, workers: int | None = None,
              chunk_runs: int | None = None) -> list[dict[str, Any]]:
    """All combinations of a sweep, simulated; the records in grid order.

    Parameters
    ----------
    data : dict
        The scenario mapping (the schema of a scenario file).
    sets : mapping of str to list
        Dotted key path -> values.
    source : str
        Named in the records and in error messages.
    base_dir : path, optional
        Directory a relative ``trajectory.csv`` is taken from.
    progress : tqdm-like or callable, optional
        In process: the engine's progress (control steps); on Dask: updated per finished chunk (runs).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:port``): chunks of the grid go there.
    workers : int, optional
        Start a local Dask cluster of this many worker processes for the sweep.
    chunk_runs : int, optional
        Combinations per Dask task (default: the grid split into about 4 chunks per worker).
    """
    runs = build_runs(data, sets, source, base_dir)
    if scheduler is None and workers is None:
        from sim.engine import simulate

        return _records(runs, simulate([sp for _, _, sp in runs], progress=progress), source)
    return _run_on_dask(data, [p for p, _, _ in runs], source, base_dir, progress, scheduler, workers, chunk_runs)


def run_sweep_traces(data: dict, sets: Mapping[str, Sequence[Any]], source: str = "sweep", base_dir=None,
                     progress: object | Callable | None = None, traces: bool = True, controller=None) -> list:
    """:func:`run_sweep` in process, returning each combination as a :class:`study.result.RunResult`
    (its record, with ``params``, under ``metrics``; the full trace beside it), or only the records with
    ``traces=False``; ``controller``: a Python law run on the per-step path
    (:func:`study.runspec.simulate_specs`)."""
    from study.result import RunResult
    from study.runspec import python_controller_label, simulate_specs

    runs = build_runs(data, sets, source, base_dir)
    results = simulate_specs([sp for _, _, sp in runs], progress=progress, controller=controller)
    records = _records(runs, results, source)
    if controller is not None:
        for rec in records:
            rec["python_controller"] = python_controller_label(controller)
    if not traces:
        return records
    return [RunResult.from_sim(rec, res) for rec, res in zip(records, results, strict=True)]


def dask_client(scheduler: str | None, workers: int | None):
    """A Dask client of the cluster at ``scheduler``, or of a new local cluster of ``workers`` processes on
    loopback (closed with the client); the caller closes it."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ScenarioError("running on a cluster needs the 'distributed' package (pip install distributed)") from None
    if scheduler is not None:
        try:
            return Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ScenarioError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc}); start one with "
                                "'dask scheduler' and workers with 'dask worker ADDRESS'") from None
    if workers is None or workers < 1:
        raise ScenarioError(f"--workers must be at least 1, got {workers}")
    # the scheduler's and the workers' HTTP servers (health and metrics routes) on free loopback ports: by
    # default the scheduler's asks for port 8787 and prints a warning whenever another program holds it
    cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0", worker_dashboard_address="127.0.0.1:0",
                           scheduler_kwargs={"dashboard": False}, processes=True)
    client = Client(cluster)
    client._abhsmc_cluster = cluster  # closed together with the client
    return client


def close_client(client) -> None:
    """Close a client of :func:`dask_client` (and its local cluster, if it started one)."""
    cluster = getattr(client, "_abhsmc_cluster", None)
    client.close()
    if cluster is not None:
        cluster.close()


def _run_on_dask(data, params_list, source, base_dir, progress, scheduler, workers, chunk_runs):
    from distributed import as_completed

    client = dask_client(scheduler, workers)
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})) or int(workers or 1))
        size = chunk_runs or max(1, math.ceil(len(params_list) / (4 * n_workers)))
        chunks = [params_list[a:a + size] for a in range(0, len(params_list), size)]
        if progress is not None and hasattr(progress, "total"):
            progress.total = len(params_list)
            progress.unit = "run"
            if hasattr(progress, "refresh"):
                progress.refresh()
        futures = [client.submit(run_chunk, data, ch, source, None if base_dir is None else str(base_dir),
                                 pure=False) for ch in chunks]
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[list | None] = [None] * len(chunks)
        for fut in as_completed(futures):
            i = index[fut.key]
            out[i] = fut.result()
            if progress is not None:
                if hasattr(progress, "update"):
                    progress.update(len(chunks[i]))
                else:
                    progress(len(chunks[i]), len(params_list))
    finally:
        close_client(client)
    return [r for ch in out for r in ch]  # type: ignore[union-attr]


def sweep_table(records: list[dict[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """Header and rows of the sweep CSV: one column per swept path, then every scalar record field."""
    if not records:
        return [], []
    paths = list(records[0]["params"])
    fields = [k for k in records[0] if k not in _NOT_IN_CSV]
    rows = [[r["params"][p] for p in paths] + [r.get(k) for k in fields] for r in records]
    return paths + fields, rows


def write_sweep_csv(records: list[dict[str, Any]], path) -> None:
    """Write the records as CSV (empty cells for None)."""
    import csv

    header, rows = sweep_table(records)
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in rows:
            w.writerow(["" if v is None else v for v in row])


#: metrics the sweep figure shows
FIGURE_METRICS = ("iae_position_m_s", "time_to_within_s", "final_position_error_m", "control_effort",
                  "peak_commanded_torque_nm")


def sweep_figure(records: list[dict[str, Any]], title: str = "sweep") -> dict:
    """A plotly figure dict: for one swept key, each of :data:`FIGURE_METRICS` against its values (lines);
    for two, a heatmap of each metric over the grid (a drop-down picks the metric); for more, the metrics
    against the combination's index."""
    paths = list(records[0]["params"]) if records else []

    def val(r, k):
        v = r.get(k)
        return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v

    def lab(v):
        return v if isinstance(v, int | float) and not isinstance(v, bool) else str(v)

    if len(paths) == 2:
        xs = list(dict.fromkeys(r["params"][paths[1]] for r in records))
        ys = list(dict.fromkeys(r["params"][paths[0]] for r in records))
        data, buttons = [], []
        for j, m in enumerate(FIGURE_METRICS):
            z = [[None] * len(xs) for _ in ys]
            for r in records:
                z[ys.index(r["params"][paths[0]])][xs.index(r["params"][paths[1]])] = val(r, m)
            data.append({"type": "heatmap", "x": [str(x) for x in xs], "y": [str(y) for y in ys], "z": z,
                         "colorscale": "Viridis", "colorbar": {"title": {"text": m}}, "visible": j == 0,
                         "hovertemplate": f"{paths[1]}=%{{x}}<br>{paths[0]}=%{{y}}<br>{m}=%{{z}}<extra></extra>"})
            buttons.append({"label": m, "method": "update",
                            "args": [{"visible": [i == j for i in range(len(FIGURE_METRICS))]}]})
        layout = {"title": {"text": title}, "xaxis": {"title": {"text": paths[1]}, "type": "category"},
                  "yaxis": {"title": {"text": paths[0]}, "type": "category"},
                  "updatemenus": [{"buttons": buttons, "x": 1.0, "y": 1.15, "xanchor": "right"}]}
        return {"data": data, "layout": layout}
    if len(paths) == 1:
        x = [lab(r["params"][paths[0]]) for r in records]
        xtitle = paths[0]
    else:
        x = list(range(len(records)))
        xtitle = "combination (" + ", ".join(paths) + ")"
    n = len(FIGURE_METRICS)
    data = []
    layout: dict[str, Any] = {"title": {"text": title}, "showlegend": False, "height": 220 * n}
    for j, m in enumerate(FIGURE_METRICS):
        ax = "" if j == 0 else str(j + 1)
        data.append({"type": "scatter", "mode": "lines+markers", "x": x, "y": [val(r, m) for r in records],
                     "name": m, "xaxis": f"x{ax}", "yaxis": f"y{ax}"})
        lo, hi = 1 - (j + 1) / n + 0.04, 1 - j / n - 0.02
        layout[f"yaxis{ax}"] = {"domain": [lo, hi], "title": {"text": m}, "anchor": f"x{ax}"}
        layout[f"xaxis{ax}"] = {"anchor": f"y{ax}", "title": {"text": xtitle if j == n - 1 else ""}}
    return {"data": data, "layout": layout}
