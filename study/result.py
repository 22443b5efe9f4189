"""One scenario's run as an object for notebooks and scripts (:func:`abhsmc.simulate`), its figure and its
trace files (CSV, MATLAB ``.mat``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from common.angles import wrap_angle

#: records per curve of a run's figure (evenly spaced; the trace files keep every record)
FIGURE_MAX_POINTS = 4000


@dataclass
class RunResult:
    """A simulated scenario: the metrics record of ``abhsmc run`` and the recorded trace.

    Attributes
    ----------
    metrics : dict
        The record ``abhsmc run --out`` writes (metrics, labels and the parsed scenario under ``config``).
    t_s : (K,) array
        Record times [s].
    state : (K, 5) array
        ``[x_m, y_m, theta_rad, v_m_s, omega_rad_s]``.
    reference : (K, 9) array
        ``[q_r, dq_r, ddq_r]`` (``q_r = [x_r, y_r, theta_r]`` [m, m, rad]).
    torque_nm : (K, 2) array
        Commanded wheel torques [N m] (right, left).
    f_true, f_hat : (K, 2) arrays
        True ``f1, f2`` and the RBF estimates [m/s^2] (NaN for BHSMC).
    sim : sim.engine.SimResult
        The engine's result itself.
    """

    metrics: dict[str, Any]
    t_s: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    torque_nm: np.ndarray
    f_true: np.ndarray
    f_hat: np.ndarray
    sim: Any = None

    @classmethod
    def from_sim(cls, record: dict[str, Any], res) -> RunResult:
        """Wrap the engine's :class:`sim.engine.SimResult` and its record."""
        return cls(metrics=record, t_s=res.t_s, state=res.state, reference=res.reference, torque_nm=res.torque,
                   f_true=res.f_true, f_hat=res.f_hat, sim=res)

    @property
    def error(self) -> np.ndarray:
        """Tracking error ``q - q_r`` (K, 3) [m, m, rad], heading wrapped to [-pi, pi)."""
        e = self.state[:, :3] - self.reference[:, :3]
        e[:, 2] = wrap_angle(e[:, 2])
        return e

    def trace(self) -> dict[str, np.ndarray]:
        """The trace as named columns (:data:`study.runspec.TRACE_COLUMNS`)."""
        from study.runspec import trace_columns

        return trace_columns(self.sim)

    def to_dataframe(self):
        """The trace as a :class:`pandas.DataFrame` (needs pandas), one row per record."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("to_dataframe() needs pandas (pip install pandas); trace() gives the same "
                              "columns as numpy arrays") from None
        return pd.DataFrame(self.trace())

    def figure(self):
        """The run's plotly figure (:func:`run_figure`) as a ``plotly.graph_objects.Figure``."""
        import plotly.graph_objects as go

        return go.Figure(run_figure(self.t_s, self.state, self.reference, self.torque_nm,
                                    title=str(self.metrics.get("scenario", "run"))))


def run_figure(t_s, state, reference, torque_nm, title: str = "run") -> dict:
    """A plotly figure dict of one run: the path in the plane with the reference; x, y, theta with their
    references; the errors; v, omega with the reference speeds; the wheel torques (at most
    :data:`FIGURE_MAX_POINTS` evenly spaced records per curve)."""
    from plotly.subplots import make_subplots

    keep = np.unique(np.linspace(0, len(t_s) - 1, min(len(t_s), FIGURE_MAX_POINTS)).round().astype(int))
    t = np.asarray(t_s, dtype=float)[keep]
    st = np.asarray(state, dtype=float)[keep]
    ref = np.asarray(reference, dtype=float)[keep]
    e = st[:, :3] - ref[:, :3]
    e[:, 2] = wrap_angle(e[:, 2])
    th_r = ref[:, 2]
    v_r = ref[:, 3] * np.cos(th_r) + ref[:, 4] * np.sin(th_r)
    fig = make_subplots(rows=4, cols=2, specs=[[{"rowspan": 4}, {}], [None, {}], [None, {}], [None, {}]],
                        subplot_titles=("path in the plane", "x, y [m], θ [rad]", "errors [m, m, rad]",
                                        "v [m/s], ω [rad/s]", "wheel torques [N m]"),
                        horizontal_spacing=0.08, vertical_spacing=0.07)
    # a reference that stays at one point (turning on the spot) is drawn as a marker: a line there has no length
    still = bool(len(ref)) and float(np.ptp(ref[:, 0]) + np.ptp(ref[:, 1])) < 1e-9
    fig.add_scatter(x=ref[:, 0], y=ref[:, 1], name="reference", mode="markers" if still else "lines",
                    line={"dash": "dash", "color": "black"}, marker={"symbol": "x", "size": 12, "color": "black"},
                    row=1, col=1)
    fig.add_scatter(x=st[:, 0], y=st[:, 1], name="robot", line={"color": "#d62728"}, row=1, col=1)
    colors = ("#1f77b4", "#2ca02c", "#9467bd")
    for j, nm in enumerate(("x", "y", "θ")):
        fig.add_scatter(x=t, y=st[:, j], name=nm, line={"color": colors[j]}, row=1, col=2)
        fig.add_scatter(x=t, y=ref[:, j], name=f"{nm}_r", line={"color": colors[j], "dash": "dash"}, row=1, col=2)
        fig.add_scatter(x=t, y=e[:, j], name=f"e_{nm}", line={"color": colors[j]}, row=2, col=2)
    fig.add_scatter(x=t, y=st[:, 3], name="v", line={"color": colors[0]}, row=3, col=2)
    fig.add_scatter(x=t, y=v_r, name="v_r", line={"color": colors[0], "dash": "dash"}, row=3, col=2)
    fig.add_scatter(x=t, y=st[:, 4], name="ω", line={"color": colors[1]}, row=3, col=2)
    fig.add_scatter(x=t, y=ref[:, 5], name="ω_r", line={"color": colors[1], "dash": "dash"}, row=3, col=2)
    tq = np.asarray(torque_nm, dtype=float)[keep]
    fig.add_scatter(x=t, y=tq[:, 0], name="T right", line={"color": colors[0]}, row=4, col=2)
    fig.add_scatter(x=t, y=tq[:, 1], name="T left", line={"color": colors[1]}, row=4, col=2)
    fig.update_xaxes(title_text="x [m]", row=1, col=1)
    fig.update_yaxes(title_text="y [m]", scaleanchor="x", scaleratio=1, row=1, col=1)
    fig.update_xaxes(title_text="t [s]", row=4, col=2)
    fig.update_layout(title={"text": title}, height=900, template="plotly_white")
    return fig.to_plotly_json()


def compare_figure(results, labels=None, title: str = "comparison") -> dict:
    """A plotly figure dict overlaying runs (:class:`RunResult`): paths with the first run's reference,
    position error ``|(x − x_r, y − y_r)|`` [m], heading error [rad] and the right-wheel torque [N m] over
    time (at most :data:`FIGURE_MAX_POINTS` records per curve)."""
    from plotly.subplots import make_subplots

    results = list(results)
    if not results:
        raise ValueError("compare() needs at least one run")
    if labels is None:
        labels = []
        for r in results:
            p = r.metrics.get("params")
            labels.append(", ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in p.items()) if p else
                          f"{r.metrics.get('scenario', 'run')} {r.metrics.get('controller', '')}".strip())
    if len(labels) != len(results):
        raise ValueError(f"compare() got {len(results)} runs and {len(labels)} labels; give one label per run")
    fig = make_subplots(rows=3, cols=2, specs=[[{"rowspan": 3}, {}], [None, {}], [None, {}]],
                        subplot_titles=("path in the plane", "position error [m]", "heading error [rad]",
                                        "right-wheel torque [N m]"), horizontal_spacing=0.08)
    ref = results[0].reference
    fig.add_scatter(x=ref[:, 0], y=ref[:, 1], name="reference", line={"dash": "dash", "color": "black"}, row=1, col=1)
    for i, (r, lab) in enumerate(zip(results, labels, strict=True)):
        keep = np.unique(np.linspace(0, len(r.t_s) - 1, min(len(r.t_s), FIGURE_MAX_POINTS)).round().astype(int))
        e = r.error[keep]
        t = r.t_s[keep]
        grp = f"run{i}"
        fig.add_scatter(x=r.state[keep, 0], y=r.state[keep, 1], name=lab, legendgroup=grp, row=1, col=1)
        color = fig.data[-1].line.color
        fig.add_scatter(x=t, y=np.hypot(e[:, 0], e[:, 1]), name=lab, legendgroup=grp, showlegend=False,
                        line={"color": color}, row=1, col=2)
        fig.add_scatter(x=t, y=e[:, 2], name=lab, legendgroup=grp, showlegend=False, line={"color": color},
                        row=2, col=2)
        fig.add_scatter(x=t, y=r.torque_nm[keep, 0], name=lab, legendgroup=grp, showlegend=False,
                        line={"color": color}, row=3, col=2)
    fig.update_yaxes(title_text="y [m]", scaleanchor="x", scaleratio=1, row=1, col=1)
    fig.update_xaxes(title_text="x [m]", row=1, col=1)
    fig.update_xaxes(title_text="t [s]", row=3, col=2)
    fig.update_layout(title={"text": title}, height=800, template="plotly_white")
    return fig.to_plotly_json()


def write_trace_mat(res, path) -> None:
    """Write a run's trace as a MATLAB ``.mat`` file (scipy), one variable per column of the CSV trace
    (:data:`study.runspec.TRACE_COLUMNS`) plus ``reference`` (K x 9)."""
    from scipy.io import savemat

    from study.runspec import trace_columns

    data = trace_columns(res)
    data["reference"] = res.reference
    savemat(str(Path(path)), data, do_compression=True, oned_as="column")


def simulate_scenario(scenario, progress=None, controller=None) -> RunResult:
    """Simulate a scenario given as a path or as a mapping of the scenario-file schema (``controller``: a
    Python law, :func:`study.runspec.run_scenario`)."""
    from study.runspec import run_scenario
    from study.scenario import ScenarioConfig, load_scenario, scenario_from_data

    if isinstance(scenario, ScenarioConfig):
        cfg, source = scenario, "scenario"
    elif isinstance(scenario, dict):
        cfg, source = scenario_from_data(scenario, source="scenario"), "scenario"
    else:
        cfg, source = load_scenario(scenario), str(scenario)
    record, res = run_scenario(cfg, progress=progress, source=source, with_result=True, controller=controller)
    return RunResult.from_sim(record, res)
