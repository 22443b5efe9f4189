"""Every input YAML format refuses a key given twice (PyYAML would silently keep the last one)."""

from __future__ import annotations

import pytest

from common.yamlio import DuplicateKeyError, safe_load_unique


def test_same_as_safe_load_without_duplicates():
    text = "base: &b {x_m: 1.0}\nd: {<<: *b, y_m: 2}\nlist: [1, {a: 2}]\n"
    assert safe_load_unique(text) == {"base": {"x_m": 1.0}, "d": {"x_m": 1.0, "y_m": 2}, "list": [1, {"a": 2}]}


@pytest.mark.parametrize("text, key, first, second", [
    ("a: 1\nb: 2\na: 3\n", "a", 1, 3),
    ("robot:\n  start: [0, 0, 0]\n  start: [1, 1, 0]\n", "start", 2, 3),
    ("obstacles:\n  - {id: o, x_m: 1, x_m: 2}\n", "x_m", 2, 2),
])
def test_duplicate_key_named_with_both_lines(text, key, first, second):
    with pytest.raises(DuplicateKeyError) as ei:
        safe_load_unique(text)
    msg = str(ei.value)
    assert f"duplicate key {key!r} (first given at line {first})" in msg
    assert ei.value.problem_mark.line + 1 == second


def test_map_world_scenario_and_service_config_refuse_duplicates(tmp_path, repo_root):
    from abhsmc.commands.serve import load_config_file
    from abhsmc.errors import UserError
    from nav.world import load_world
    from planner.maps import MapFormatError, load_map
    from sim.world import WorldConfigError
    from study.scenario import ScenarioError, load_scenario

    m = tmp_path / "m.yaml"
    m.write_text("image: m.pgm\nresolution: 0.05\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\n"
                 "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    (tmp_path / "m.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes([254] * 16))
    with pytest.raises(MapFormatError, match="duplicate key 'resolution'"):
        load_map(m)
    w = tmp_path / "w.yaml"
    w.write_text("map: m.yaml\ngoal: [1, 1]\ngoal: [0.1, 0.1]\n")
    with pytest.raises(WorldConfigError, match="duplicate key 'goal'"):
        load_world(w)
    s = tmp_path / "s.yaml"
    s.write_text((repo_root / "examples/scenarios/line_nominal_abhsmc.yaml").read_text() + "\nname: again\n")
    with pytest.raises(ScenarioError, match="duplicate key 'name'"):
        load_scenario(s)
    c = tmp_path / "c.yaml"
    c.write_text("port: 8001\nport: 8002\n")
    with pytest.raises(UserError, match="duplicate key 'port'"):
        load_config_file(str(c))


def test_read_yaml_file_errors_are_one_line_of_the_callers_type(tmp_path):
    from common.yamlio import read_yaml_file

    class FileError(ValueError):
        pass

    with pytest.raises(FileError, match=r"nope.yaml: no such file; see examples/$"):
        read_yaml_file(tmp_path / "nope.yaml", FileError, "see examples/")
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"a: \xff\xfe\n")
    with pytest.raises(FileError, match="cannot read the file"):
        read_yaml_file(bad, FileError)
    bad.write_text("a: [1, 2\nb: 3\n")
    with pytest.raises(FileError) as ei:
        read_yaml_file(bad, FileError)
    assert "\n" not in str(ei.value) and "not valid YAML at line 2, column 2" in str(ei.value)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert read_yaml_file(empty, FileError) is None


def test_yaml_1_2_floats_with_an_exponent_are_numbers(tmp_path):
    """``1e-1``, ``1e5``, ``1.0e5`` are strings to YAML 1.1 (PyYAML) but floats to YAML 1.2 (yaml-cpp, which
    writes ``1e-05``): read as numbers; ints, quoted strings and words stay what they were."""
    got = safe_load_unique("a: 1e-1\nb: 1e5\nc: 1.0e5\nd: -2.5E-3\ne: .5e1\nf: 7\ng: '1e5'\nh: 1e\ni: 0x10\n")
    assert got == {"a": 0.1, "b": 1e5, "c": 1e5, "d": -2.5e-3, "e": 5.0, "f": 7, "g": "1e5", "h": "1e", "i": 16}
    assert type(got["f"]) is int
    from planner.maps import load_map

    (tmp_path / "m.pgm").write_bytes(b"P5\n2 2\n255\n" + bytes([254, 0, 254, 254]))
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 5e-2\norigin: [1e-05, -2e1, 0]\n")
    m = load_map(tmp_path / "m.yaml")
    assert m.resolution_m == 0.05 and m.origin == (1e-05, -20.0, 0.0)
