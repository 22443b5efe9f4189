"""The gain specification of each controller, derived from the JSON schema of its gains model.

:func:`gain_specs` lists, per gain of a controller, its JSON type, unit, description, default, the
admissible range, its Table 2 value and its symbol. The robot process sends it with its gains message,
so a receiver (the service, a page) can check a value and show the range without importing the law;
the documentation's gain table (:func:`gain_table_markdown`) is made from the same specification.

Where each part comes from
--------------------------
* everything about one gain: ``model_json_schema()`` of the gains model (:mod:`controller.gains`):
  ``type``, ``default``, ``description``, the bounds (``minimum`` / ``exclusiveMinimum`` /
  ``maximum`` / ``exclusiveMaximum``, from the fields' ``gt`` / ``ge`` / ``lt`` / ``le``), the choices of a
  string gain (``enum``) and the extra keys ``unit``, ``paper`` and ``symbol``;
* given the control period, the sampled-data stability and envelope conditions of
  :func:`controller.gains.sampled_conditions`, solved for each gain with the others as they are.
  Other conditions that tie gains together (``b_min <= width0 <= b_max``) are left to the gains model.

The values are plain data (dicts of str, float, bool, list), keyed like ``protocol.messages.GainSpec``.
"""

from __future__ import annotations

from typing import Any

from controller import gains as G
from controller import registry

#: the keys of one spec, in the order of ``protocol.messages.GainSpec``
SPEC_KEYS = ("name", "type", "unit", "description", "default", "minimum", "maximum", "exclusive_minimum",
             "exclusive_maximum", "choices", "paper", "symbol")


def _spec(name: str, prop: dict[str, Any]) -> dict[str, Any]:
    """One gain's spec from its property in the model's JSON schema."""
    spec: dict[str, Any] = {"name": name, "unit": prop.get("unit"), "description": prop.get("description", ""),
                            "default": prop.get("default")}
    if "enum" in prop:
        spec.update(type="string", choices=list(prop["enum"]))
    else:
        spec["type"] = prop.get("type", "number")
        lo, xlo = (prop["exclusiveMinimum"], True) if "exclusiveMinimum" in prop else (prop.get("minimum"), False)
        hi, xhi = (prop["exclusiveMaximum"], True) if "exclusiveMaximum" in prop else (prop.get("maximum"), False)
        spec.update(minimum=None if lo is None else float(lo), maximum=None if hi is None else float(hi),
                    exclusive_minimum=xlo, exclusive_maximum=xhi)
    spec.update(paper=prop.get("paper"), symbol=prop.get("symbol"))
    return spec


def model_specs(model: type) -> dict[str, dict[str, Any]]:
    """``{gain name: spec dict}`` of a gains model, in field order, from its ``model_json_schema()``."""
    props = model.model_json_schema()["properties"]
    return {name: _spec(name, props[name]) for name in model.model_fields}


def gain_specs(controller_id: str, control_period_s: float | None = None, current: dict[str, Any] | None = None,
               **envelope) -> dict[str, dict[str, Any]]:
    """The gain specification of ``controller_id``: ``{gain name: spec dict}`` in field order.

    Parameters
    ----------
    controller_id : str
    control_period_s : float, optional
        The control period [s] the law runs at. If given, each number gain's range also keeps the
        sampled-data conditions (:func:`controller.gains.sampled_conditions`) true with the other gains
        at their ``current`` values: the range a value typed alone may take.
    current : dict, optional
        The gains in force (default: the defaults); only used with ``control_period_s``.
    **envelope
        ``b1``, ``b2``, ``torque_limit_nm``, ``max_speed_m_s`` as in :func:`controller.gains.sampled_conditions`.

    Raises
    ------
    controller.gains.GainError
        For an unknown controller id (with a "did you mean" hint), or ``current`` gains that are not valid.
    """
    cls = G.gains_type(controller_id)
    specs = model_specs(cls)
    if control_period_s is None:
        return specs
    gains = G.gains_from_dict(controller_id, current)
    if not all(c.holds for c in G.sampled_conditions(gains, control_period_s, **envelope)):
        return specs  # the gains in force already break a condition: no meaningful range around them
    for name, spec in specs.items():
        if spec["type"] != "number":
            continue
        lo, hi = G.sampled_range(gains, name, control_period_s, **envelope)
        if hi is not None and (spec["maximum"] is None or hi < spec["maximum"]):
            spec.update(maximum=hi, exclusive_maximum=False)
        if lo is not None and (spec["minimum"] is None or lo > spec["minimum"]):
            spec.update(minimum=lo, exclusive_minimum=False)
    return specs


def _range_text(spec: dict[str, Any]) -> str:
    if spec["type"] == "string":
        return ", ".join(f"`{c}`" for c in spec["choices"])
    lo, hi = spec["minimum"], spec["maximum"]
    left = "(" if lo is None or spec["exclusive_minimum"] else "["
    right = ")" if hi is None or spec["exclusive_maximum"] else "]"
    return f"{left}{'-∞' if lo is None else f'{lo:.4g}'}, {'∞' if hi is None else f'{hi:.4g}'}{right}"


def _value_text(value: Any) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.4g}"
    return f"`{value}`" if isinstance(value, str) else str(value)


def gain_table_markdown(controller_ids: tuple[str, ...] | None = None) -> str:
    """The documentation's gain table (Markdown), one row per gain of the given controllers (default: the
    paper's three), in the order of the first controller that has the gain.

    Columns: gain, symbol, unit, Table 2 value, default, range the gains model enforces (without a control
    period), the controllers that have it, description.
    """
    ids = controller_ids or registry.PAPER_CONTROLLER_IDS
    rows: dict[str, dict[str, Any]] = {}
    owners: dict[str, list[str]] = {}
    for cid in ids:
        for name, spec in gain_specs(cid).items():
            rows.setdefault(name, spec)
            owners.setdefault(name, []).append(cid)
    lines = ["| gain | symbol | unit | Table 2 | default | range | controllers | description |",
             "|---|---|---|---|---|---|---|---|"]
    for name, spec in rows.items():
        desc = spec["description"].replace("|", "\\|")
        lines.append(f"| `{name}` | {spec['symbol'] or ''} | {spec['unit'] or '–'} | {_value_text(spec['paper'])} | "
                     f"{_value_text(spec['default'])} | {_range_text(spec)} | {', '.join(owners[name])} | {desc} |")
    return "\n".join(lines) + "\n"


__all__ = ["SPEC_KEYS", "gain_specs", "gain_table_markdown", "model_specs"]
