"""planner.maps: map_server semantics on the real maps, PGM P5/P2, exact round trips, YAML errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.maps import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    MapFormatError,
    OccupancyMap,
    load_map,
    pixel_lut,
    read_pgm,
    save_map,
    write_pgm,
)

REAL_MAPS = {
    # name: (width, height, resolution, origin)
    "turtlebot3_world": (384, 384, 0.05, (-10.0, -10.0, 0.0)),
    "linorobot_lab": (768, 608, 0.05, (-13.8, -15.4, 0.0)),
    "willow_garage": (566, 608, 0.10, (0.0, 0.0, 0.0)),
}


@pytest.mark.parametrize("name", sorted(REAL_MAPS))
def test_real_map_metadata_and_threshold_semantics(shared_data, name):
    w, h, res, origin = REAL_MAPS[name]
    m = load_map(shared_data / "maps" / f"{name}.yaml")
    assert (m.width, m.height) == (w, h)
    assert m.resolution_m == res and m.origin == origin
    img = read_pgm(shared_data / "maps" / f"{name}.pgm")
    assert img.shape == (h, w)
    # map_server rule, computed independently per pixel: p = (255 - v) / 255
    p = (255.0 - img.astype(float)) / 255.0
    expected = np.where(p > 0.65, OCCUPIED, np.where(p < 0.196, FREE, UNKNOWN))
    # image row 0 is the top (max y): grid row 0 is the image's last row
    np.testing.assert_array_equal(m.grid, expected[::-1])
    assert set(np.unique(m.grid)) <= {UNKNOWN, FREE, OCCUPIED}


def test_willow_grey_levels_hit_all_three_classes(shared_data):
    img = read_pgm(shared_data / "maps" / "willow_garage.pgm")
    assert len(np.unique(img)) == 150
    m = load_map(shared_data / "maps" / "willow_garage.yaml")
    counts = {v: int((m.grid == v).sum()) for v in (UNKNOWN, FREE, OCCUPIED)}
    assert all(c > 0 for c in counts.values())
    # thresholds exactly at their boundaries: pixel 90 -> p = 0.647 (not > 0.65), 89 -> 0.651
    lut = pixel_lut(False, 0.65, 0.196, "trinary")
    assert lut[89] == OCCUPIED and lut[90] == UNKNOWN
    # free: p < 0.196 <=> pixel > 205.02; 205 -> p = 0.19608 (unknown), 206 -> free
    assert lut[205] == UNKNOWN and lut[206] == FREE
    assert lut[254] == FREE and lut[0] == OCCUPIED


def test_negate_and_scale_and_raw_modes():
    neg = pixel_lut(True, 0.65, 0.196, "trinary")
    assert neg[0] == FREE and neg[255] == OCCUPIED
    scale = pixel_lut(False, 0.65, 0.196, "scale")
    # pixel 128: p = 127/255 = 0.498; 1 + 98 (p - 0.196)/(0.65 - 0.196) = 66.2 -> 66
    assert scale[128] == int(1 + 98 * ((127 / 255) - 0.196) / (0.65 - 0.196))
    assert scale[0] == OCCUPIED and scale[254] == FREE
    raw = pixel_lut(False, 0.65, 0.196, "raw")
    assert raw[37] == 37 and raw[100] == OCCUPIED and raw[255] == UNKNOWN
    # no occupancy value (101..254): unknown, as Nav2 reads raw maps (never a negative int8 that reads as free)
    assert all(raw[p] == UNKNOWN for p in range(101, 256))
    assert pixel_lut(True, 0.65, 0.196, "raw")[255 - 200] == UNKNOWN  # negated: pixel 55 is value 200


def test_a_raw_map_wall_of_value_200_blocks_the_planner(tmp_path):
    from planner.astar import AStarPlanner
    from planner.costmap import Costmap2D
    from planner.errors import PlannerError
    from planner.types import Pose2D

    img = np.zeros((20, 40), np.uint8)  # raw mode: pixel 0 = free
    img[0, :] = img[-1, :] = img[:, 0] = img[:, -1] = 100
    img[:, 20] = 200  # a wall across the room, of a value no occupancy has
    (tmp_path / "r.pgm").write_bytes(b"P5\n40 20\n255\n" + img.tobytes())
    (tmp_path / "r.yaml").write_text("image: r.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nmode: raw\n")
    m = load_map(tmp_path / "r.yaml")
    assert (m.grid[:, 20] == UNKNOWN).all()
    planner = AStarPlanner(Costmap2D(m, robot_radius_m=0.0))
    with pytest.raises(PlannerError):
        planner.create_plan(Pose2D(0.5, 0.5, 0.0), Pose2D(3.5, 0.5, 0.0))


@pytest.mark.parametrize("name", sorted(REAL_MAPS))
@pytest.mark.parametrize("binary", [True, False])
def test_round_trip_real_maps_exact(shared_data, tmp_path, name, binary):
    m = load_map(shared_data / "maps" / f"{name}.yaml")
    pgm = save_map(m, tmp_path / f"{name}.yaml", binary=binary)
    assert pgm.read_bytes()[:2] == (b"P5" if binary else b"P2")
    m2 = load_map(tmp_path / f"{name}.yaml")
    np.testing.assert_array_equal(m2.grid, m.grid)
    assert (m2.resolution_m, m2.origin, m2.negate, m2.occupied_thresh, m2.free_thresh, m2.mode) == (
        m.resolution_m, m.origin, m.negate, m.occupied_thresh, m.free_thresh, m.mode,
    )


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
@pytest.mark.parametrize("negate", [False, True])
def test_round_trip_all_representable_values(tmp_path, mode, negate):
    lut = pixel_lut(negate, 0.65, 0.196, mode)
    values = np.unique(lut)
    rng = np.random.default_rng(3)
    grid = rng.choice(values, size=(17, 23)).astype(np.int8)
    m = OccupancyMap(grid, 0.025, (1.5, -2.25, 0.3), negate=negate, mode=mode)
    save_map(m, tmp_path / "m.yaml")
    m2 = load_map(tmp_path / "m.yaml")
    np.testing.assert_array_equal(m2.grid, grid)
    assert m2.origin == m.origin and m2.mode == mode and m2.negate == negate


def test_unrepresentable_value_refused(tmp_path):
    m = OccupancyMap(np.array([[0, 50]], dtype=np.int8), 0.05)
    with pytest.raises(ValueError, match="mode 'scale' or 'raw'"):
        save_map(m, tmp_path / "bad.yaml")


def test_p2_reader_with_comments_and_orientation(tmp_path):
    (tmp_path / "a.pgm").write_bytes(b"P2\n# a comment\n3 2\n# another\n255\n0 254 205\n254 254 0\n")
    (tmp_path / "a.yaml").write_text("image: a.pgm\nresolution: 0.5\norigin: [1.0, 2.0, 0.0]\n")
    m = load_map(tmp_path / "a.yaml")
    # top image row (0 254 205) is the highest y: grid row 1
    np.testing.assert_array_equal(m.grid, [[FREE, FREE, OCCUPIED], [OCCUPIED, FREE, UNKNOWN]])
    # origin is the lower-left corner of cell (0, 0): its centre is origin + res/2
    x, y = m.cell_to_world(0, 0)
    assert (float(x), float(y)) == (1.25, 2.25)
    assert m.value_at(1.1, 2.1) == FREE  # lower-left = first pixel of the bottom image row (254)
    assert m.value_at(1.1, 2.9) == OCCUPIED  # upper-left = first pixel of the top image row (0)
    assert m.value_at(2.4, 2.9) == UNKNOWN
    with pytest.raises(ValueError, match="outside the map"):
        m.value_at(0.9, 2.1)


def test_maxval_scaling(tmp_path):
    write_pgm(tmp_path / "x.pgm", np.array([[0, 255]], dtype=np.uint8), binary=False)
    (tmp_path / "y.pgm").write_bytes(b"P5\n2 1\n15\n\x00\x0f")
    np.testing.assert_array_equal(read_pgm(tmp_path / "y.pgm"), [[0, 255]])
    np.testing.assert_array_equal(read_pgm(tmp_path / "x.pgm"), [[0, 255]])
    # SDL_image (map_server's reader) truncates: 21 * 255 / 26 = 205.96 -> 205, unknown at the standard
    # thresholds (rounded to 206 it was free)
    (tmp_path / "z.pgm").write_bytes(b"P5\n3 1\n26\n" + bytes([21, 13, 26]))
    np.testing.assert_array_equal(read_pgm(tmp_path / "z.pgm"), [[205, 127, 255]])
    for maxval in range(1, 255):
        (tmp_path / "w.pgm").write_bytes(b"P5\n%d 1\n%d\n" % (maxval + 1, maxval) + bytes(range(maxval + 1)))
        np.testing.assert_array_equal(read_pgm(tmp_path / "w.pgm")[0], [v * 255 // maxval for v in range(maxval + 1)])


def test_world_cell_transforms_vectorised_and_inverse():
    m = OccupancyMap(np.zeros((40, 60), dtype=np.int8), 0.1, (-1.0, 2.0, 0.0))
    ix = np.array([0, 5, 59, 12])
    iy = np.array([0, 7, 39, 30])
    x, y = m.cell_to_world(ix, iy)
    np.testing.assert_allclose(x, -1.0 + (ix + 0.5) * 0.1)
    np.testing.assert_allclose(y, 2.0 + (iy + 0.5) * 0.1)
    jx, jy = m.world_to_cell(x, y)
    np.testing.assert_array_equal(jx, ix)
    np.testing.assert_array_equal(jy, iy)
    assert not m.contains(-1.01, 2.5) and m.contains(-0.99, 2.01) and not m.contains(5.0, 2.5)


def test_rotated_origin_transform():
    m = OccupancyMap(np.zeros((10, 10), dtype=np.int8), 1.0, (2.0, 3.0, math.pi / 2))
    # cell (0, 0) centre: origin + R(90 deg) (0.5, 0.5) = (2 - 0.5, 3 + 0.5)
    x, y = m.cell_to_world(0, 0)
    assert math.isclose(float(x), 1.5) and math.isclose(float(y), 3.5)
    x, y = m.cell_to_world(3, 1)  # (3.5, 1.5) rotated -> (-1.5, 3.5)
    assert math.isclose(float(x), 0.5) and math.isclose(float(y), 6.5)
    jx, jy = m.world_to_cell(x, y)
    assert (int(jx), int(jy)) == (3, 1)


@pytest.mark.parametrize("origin, res", [((0.0, 0.0, 0.0), 0.05), ((0.3, -0.2, 0.4), 0.0173), ((1e3, -1e3, 3.0), 1.0)])
def test_scalar_world_to_cell_equals_the_array_form(origin, res):
    # points on and near cell edges (where floor decides), far away, and not finite
    m = OccupancyMap(np.zeros((7, 9), dtype=np.int8), res, origin)
    rng = np.random.default_rng(3)
    pts = np.concatenate([rng.normal(0, 5, (500, 2)), np.round(rng.normal(0, 5, (500, 2)) / res) * res,
                          rng.choice([1e308, -1e308, 3e18, np.nan, np.inf, -np.inf, 0.0], (100, 2))])
    for x, y in pts:
        with np.errstate(all="ignore"):
            expected = tuple(int(v) for v in m.world_to_cell(x, y))
        assert m.world_to_cell_scalar(x, y) == expected, (x, y)


def _write_yaml(tmp_path, text):
    write_pgm(tmp_path / "m.pgm", np.full((2, 2), 254, dtype=np.uint8))
    p = tmp_path / "m.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text, needle",
    [
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nocupied_thresh: 0.6\n", "did you mean 'occupied_thresh'"),
        ("image: m.pgm\norigin: [0, 0, 0]\n", "resolution: missing"),
        ("image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\n", "resolution: must be > 0"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0]\n", "origin: expected [x_m, y_m, yaw_rad]"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 2\n", "negate: must be 0 or 1"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: trinay\n", "did you mean 'trinary'"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nfree_thresh: 0.9\n", "free_thresh: 0.9 is above occupied_thresh"),
        ("image: nothere.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", "image: file"),
        ("image: m.pgm\nresolution: abc\norigin: [0, 0, 0]\n", "resolution: expected a number"),
        ("- just\n- a list\n", "must be a mapping"),
        ("image: m.pgm\nresolution: .nan\norigin: [0, 0, 0]\n", "resolution: must be finite, got nan"),
        ("image: m.pgm\nresolution: true\norigin: [0, 0, 0]\n", "resolution: expected a number, got True"),
        ("", "image: missing"),
        ("image: m.pgm\nresolution: 0.05\nresolution: 0.1\norigin: [0, 0, 0]\n", "duplicate key 'resolution'"),
    ],
)
def test_bad_yaml_names_the_key(tmp_path, text, needle):
    with pytest.raises(MapFormatError, match=needle.replace("[", r"\[").replace("(", r"\(")):
        load_map(_write_yaml(tmp_path, text))


def test_every_problem_of_a_map_yaml_at_once(tmp_path):
    p = _write_yaml(tmp_path, "image: m.pgm\nresolution: -1\norigin: [0, 0]\nnegate: 2\nmode: trinay\n")
    with pytest.raises(MapFormatError) as exc:
        load_map(p)
    assert str(exc.value).splitlines() == [
        f"{p}: invalid map YAML:",
        "  resolution: must be > 0, got -1",
        "  origin: expected [x_m, y_m, yaw_rad], got [0, 0]",
        "  negate: must be 0 or 1, got 2",
        "  mode: unknown mode 'trinay' — did you mean 'trinary'? (choose one of trinary, scale, raw)",
    ]


def test_bad_pgm(tmp_path):
    (tmp_path / "m.pgm").write_bytes(b"P6\n2 2\n255\n" + bytes(12))
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFormatError, match="not a PGM"):
        load_map(tmp_path / "m.yaml")
    (tmp_path / "m.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes(3))
    with pytest.raises(MapFormatError, match="truncated"):
        load_map(tmp_path / "m.yaml")


@pytest.mark.parametrize("grid", [np.array([[0.0, 0.5]]), np.array([[0, 200]]), np.array([[0.0, np.nan]])])
def test_grid_values_that_do_not_fit_int8_refused(grid):
    with pytest.raises(ValueError, match="integers that fit int8"):  # the int8 cast truncated/wrapped them
        OccupancyMap(grid, 0.05)


def test_absurd_world_points_map_outside_the_grid_without_warnings():
    import warnings

    m = OccupancyMap(np.zeros((40, 60), dtype=np.int8), 0.1, (-1.0, 2.0, 0.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ix, iy = m.world_to_cell(np.array([1e308, -1e308, np.nan, np.inf, 0.55]),
                                 np.array([0.0, 1e300, 2.5, 2.5, 2.25]))
    assert list(m.in_bounds(ix, iy)) == [False, False, False, False, True]
    assert (int(ix[-1]), int(iy[-1])) == (15, 2)
