"""ROS ``map_server`` occupancy maps: YAML + PGM load/save and world<->cell transforms.

Conventions (the same as ``nav_msgs/OccupancyGrid``)
----------------------------------------------------
* ``OccupancyMap.grid`` is an ``int8`` array of shape ``(height, width)`` indexed
  ``grid[iy, ix]``: ``ix`` is the column (along the map's x axis), ``iy`` the row
  (along its y axis). **Row 0 is the lowest y** (the bottom of the picture), as
  in the OccupancyGrid data array; the PGM image stores the top row first, so
  rows are flipped exactly once, when reading or writing the image.
* Values: ``-1`` unknown, ``0`` free, ``100`` occupied; ``mode: scale`` also
  produces ``1..99``; ``mode: raw`` stores the (negated) pixel value when it is a valid
  occupancy (``0..100``) and ``-1`` (unknown) for every other value (101..255), as Nav2's
  map_server does; ROS 1's map_server wrote them as int8 (200 became -56, free to a reader
  that compares signed values, lethal to costmap_2d, which reads the byte unsigned).
* ``origin = (x_m, y_m, yaw_rad)`` is the pose of the lower-left corner of the
  lower-left cell (map_server's "pose of the lower-left pixel").
* Every public function takes and returns metres and radians. Cell centres are
  at ``origin + R(yaw) @ ((ix + 0.5) * res, (iy + 0.5) * res)``. The only code
  converting between the two is :meth:`OccupancyMap.world_to_cell` and
  :meth:`OccupancyMap.cell_to_world`.

Loading follows ``map_server``'s ``image_loader``: the pixel value after
``negate`` gives ``p = (255 - pixel) / 255``; occupied (100) if
``p > occupied_thresh``, free (0) if ``p < free_thresh``, else unknown (-1) in
``trinary`` mode or ``1 + 98 * (p - free) / (occ - free)`` (truncated) in ``scale``
mode. Saving writes, for each value, a pixel that loads back to that same value
(map_saver's 254 / 0 / 205 when they qualify), so save -> load is exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, StringConstraints, ValidationInfo, field_validator

from common.config import ConfigError, Number, PositiveNumber, StrictModel, parse

UNKNOWN = -1
FREE = 0
OCCUPIED = 100

MODES = ("trinary", "scale", "raw")


#: a cell index this far out lies outside any grid [cells]; world points beyond it map to it
_FAR_CELLS = 2.0 ** 62

class MapFormatError(ConfigError):
    """A map YAML or PGM file is malformed; the message names the file, the key and the fix."""


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """A 2D occupancy grid with its map_server metadata.

    Attributes
    ----------
    grid : ndarray of int8, shape (height, width)
        ``grid[iy, ix]``; row 0 is the lowest y (OccupancyGrid order).
        -1 unknown, 0 free, 100 occupied (1..99 in ``scale`` mode).
    resolution_m : float
        Cell edge length [m].
    origin : tuple of float
        ``(x_m, y_m, yaw_rad)`` of the lower-left corner of cell (0, 0).
    negate, occupied_thresh, free_thresh, mode
        The map_server parameters used to read the image (kept so that a save
        writes the same YAML back).
    """

    grid: np.ndarray
    resolution_m: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    mode: str = "trinary"
    _cos: float = field(init=False, repr=False)
    _sin: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        grid = np.asarray(self.grid)
        if grid.ndim != 2 or grid.size == 0:
            raise ValueError(f"OccupancyMap.grid must be a non-empty 2D array, got shape {grid.shape}")
        if grid.dtype != np.int8:
            # the int8 cast would wrap 200 and truncate 0.5 (or NaN) silently
            if not (grid.min() >= -128 and grid.max() <= 127) or not np.all(grid == np.rint(grid)):
                raise ValueError(
                    f"OccupancyMap.grid values must be integers that fit int8 (-1 unknown, 0 free, 100 occupied, "
                    f"1..99 scaled), got {grid.dtype} values in [{grid.min()}, {grid.max()}]; "
                    "convert occupancy probabilities with np.rint(100 * p)"
                )
            grid = grid.astype(np.int8)
        grid = np.ascontiguousarray(grid)
        grid.setflags(write=False)
        object.__setattr__(self, "grid", grid)
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise ValueError(f"resolution_m must be a positive number of metres, got {self.resolution_m!r}")
        origin = tuple(float(v) for v in self.origin)
        if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
            raise ValueError(f"origin must be three finite numbers [x_m, y_m, yaw_rad], got {self.origin!r}")
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "resolution_m", float(self.resolution_m))
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if not (0.0 <= self.free_thresh <= self.occupied_thresh <= 1.0):
            raise ValueError(
                f"thresholds must satisfy 0 <= free_thresh <= occupied_thresh <= 1, got "
                f"free_thresh={self.free_thresh}, occupied_thresh={self.occupied_thresh}"
            )
        object.__setattr__(self, "_cos", math.cos(origin[2]))
        object.__setattr__(self, "_sin", math.sin(origin[2]))

    # ----------------------------------------------------------------- shape
    @property
    def width(self) -> int:
        """Number of columns (cells along the map x axis)."""
        return int(self.grid.shape[1])

    @property
    def height(self) -> int:
        """Number of rows (cells along the map y axis)."""
        return int(self.grid.shape[0])

    @property
    def size_m(self) -> tuple[float, float]:
        """Map extent ``(width_m, height_m)`` along its own axes [m]."""
        return self.width * self.resolution_m, self.height * self.resolution_m

    # ------------------------------------------------------------ transforms
    def world_to_map_continuous(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """World point(s) -> continuous cell coordinates ``(u, v)`` [cells].

        ``u`` runs along the columns and ``v`` along the rows; cell ``(ix, iy)``
        covers ``ix <= u < ix + 1``, ``iy <= v < iy + 1``.
        """
        dx = np.asarray(x_m, dtype=float) - self.origin[0]
        dy = np.asarray(y_m, dtype=float) - self.origin[1]
        u = (self._cos * dx + self._sin * dy) / self.resolution_m
        v = (-self._sin * dx + self._cos * dy) / self.resolution_m
        return u, v

    def world_to_cell(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """World point(s) [m] -> integer cell indices ``(ix, iy)`` (column, row).

        Vectorised; scalars give 0-d arrays. Indices may lie outside the grid:
        check with :meth:`in_bounds`.
        """
        with np.errstate(over="ignore", invalid="ignore"):  # an absurd point is just far outside the grid
            u, v = self.world_to_map_continuous(x_m, y_m)
        # beyond +-2^62 cells (and NaN) the index is still outside every grid, but stays a valid int64
        u = np.nan_to_num(np.clip(u, -_FAR_CELLS, _FAR_CELLS), nan=-_FAR_CELLS)
        v = np.nan_to_num(np.clip(v, -_FAR_CELLS, _FAR_CELLS), nan=-_FAR_CELLS)
        return np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)

    def world_to_cell_scalar(self, x_m: float, y_m: float) -> tuple[int, int]:
        """:meth:`world_to_cell` of ONE point as two Python ints: the same arithmetic in IEEE doubles, the
        same clipping (NaN to -2^62), without numpy's per-call overhead (~30 us; a planner asks per query)."""
        dx = float(x_m) - self.origin[0]
        dy = float(y_m) - self.origin[1]
        u = (self._cos * dx + self._sin * dy) / self.resolution_m
        v = (-self._sin * dx + self._cos * dy) / self.resolution_m
        u = -_FAR_CELLS if u != u else min(max(u, -_FAR_CELLS), _FAR_CELLS)
        v = -_FAR_CELLS if v != v else min(max(v, -_FAR_CELLS), _FAR_CELLS)
        return math.floor(u), math.floor(v)

    def cell_to_world(self, ix, iy) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices ``(ix, iy)`` (column, row) -> world coordinates of the cell centre [m]."""
        u = (np.asarray(ix, dtype=float) + 0.5) * self.resolution_m
        v = (np.asarray(iy, dtype=float) + 0.5) * self.resolution_m
        x = self.origin[0] + self._cos * u - self._sin * v
        y = self.origin[1] + self._sin * u + self._cos * v
        return x, y

    def in_bounds(self, ix, iy) -> np.ndarray:
        """True where cell ``(ix, iy)`` lies inside the grid (vectorised)."""
        ix = np.asarray(ix)
        iy = np.asarray(iy)
        return (ix >= 0) & (ix < self.width) & (iy >= 0) & (iy < self.height)

    def contains(self, x_m, y_m) -> np.ndarray:
        """True where world point(s) [m] fall inside the map (vectorised)."""
        return self.in_bounds(*self.world_to_cell(x_m, y_m))

    def value_at(self, x_m: float, y_m: float) -> int:
        """Occupancy value of the cell containing ``(x_m, y_m)``; raises ``ValueError`` outside the map."""
        ix, iy = self.world_to_cell(x_m, y_m)
        if not self.in_bounds(ix, iy):
            raise ValueError(f"point ({x_m:.3f} m, {y_m:.3f} m) is outside the map")
        return int(self.grid[int(iy), int(ix)])

    # ---------------------------------------------------------------- masks
    @property
    def occupied_mask(self) -> np.ndarray:
        """Cells that are occupied (value 100; in scale mode values >= 100 only)."""
        return self.grid >= OCCUPIED

    @property
    def unknown_mask(self) -> np.ndarray:
        """Cells that are unknown (value -1)."""
        return self.grid == UNKNOWN


# ============================================================== pixel rules
def pixel_lut(negate: bool, occupied_thresh: float, free_thresh: float, mode: str) -> np.ndarray:
    """Occupancy value (int8) for every 8-bit pixel value, following map_server's image_loader.

    Returns
    -------
    ndarray of int8, shape (256,)
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    pix = np.arange(256, dtype=float)
    if negate:
        pix = 255.0 - pix
    if mode == "raw":
        raw = pix.astype(np.int16)
        raw[raw > OCCUPIED] = UNKNOWN  # no occupancy value: unknown, as Nav2's map_server reads it
        return raw.astype(np.int8)
    occ = (255.0 - pix) / 255.0
    out = np.full(256, UNKNOWN, dtype=np.int16)
    if mode == "scale":
        span = occupied_thresh - free_thresh
        if span > 0:
            ratio = (occ - free_thresh) / span
            out = (1.0 + 98.0 * ratio).astype(np.int16)  # C++ double -> int8 truncation
    out[occ > occupied_thresh] = OCCUPIED
    out[occ < free_thresh] = FREE
    return out.astype(np.int8)


def _inverse_lut(lut: np.ndarray) -> dict[int, int]:
    """For every value the LUT produces, the pixel to write (map_saver's 254/0/205 preferred)."""
    inverse: dict[int, int] = {}
    preferred = (254, 0, 205)
    for p in preferred:
        inverse.setdefault(int(lut[p]), p)
    for p in range(256):
        inverse.setdefault(int(lut[p]), p)
    return inverse


# ===================================================================== PGM
def _pgm_tokens(data: bytes, count: int, path: str) -> tuple[list[bytes], int]:
    """Read ``count`` whitespace-separated header tokens (skipping ``#`` comments); return them and the offset."""
    tokens: list[bytes] = []
    i = 0
    n = len(data)
    while len(tokens) < count:
        while i < n and data[i : i + 1].isspace():
            i += 1
        if i >= n:
            raise MapFormatError(f"{path}: PGM header ends early (expected magic, width, height, maxval)")
        if data[i : i + 1] == b"#":
            while i < n and data[i : i + 1] not in (b"\n", b"\r"):
                i += 1
            continue
        j = i
        while j < n and not data[j : j + 1].isspace() and data[j : j + 1] != b"#":
            j += 1
        tokens.append(data[i:j])
        i = j
    return tokens, i


def read_pgm(path: str | FsPath) -> np.ndarray:
    """Read a binary (P5) or ASCII (P2) PGM with maxval <= 255.

    Returns
    -------
    ndarray of uint8, shape (rows, cols)
        In image order: row 0 is the **top** of the picture.
    """
    path = str(path)
    try:
        data = FsPath(path).read_bytes()
    except OSError as exc:
        raise MapFormatError(f"cannot read map image {path}: {exc.strerror}") from exc
    return parse_pgm(data, path)


def parse_pgm(data: bytes, path: str = "<map image>", max_pixels: int | None = None) -> np.ndarray:
    """:func:`read_pgm` of the file's bytes (``path`` names it in errors).

    Parameters
    ----------
    max_pixels : int, optional
        Refuse an image of more pixels than this (checked on the header, before any pixel is read).

    Raises
    ------
    MapFormatError
        Not a P5/P2 PGM, a bad header, too many pixels, truncated or out-of-range pixel data.
    """
    (magic, w_tok, h_tok, max_tok), off = _pgm_tokens(data, 4, path)
    if magic not in (b"P5", b"P2"):
        raise MapFormatError(
            f"{path}: not a PGM image (magic {magic[:8]!r}); only P5 (binary) and P2 (ASCII) greyscale PGM "
            "are supported - convert the image with e.g. `convert map.png map.pgm`"
        )
    try:
        width, height, maxval = int(w_tok), int(h_tok), int(max_tok)
    except ValueError as exc:
        raise MapFormatError(f"{path}: PGM header has a non-integer width/height/maxval") from exc
    if width <= 0 or height <= 0:
        raise MapFormatError(f"{path}: PGM size {width}x{height} is empty")
    if max_pixels is not None and width * height > max_pixels:
        raise MapFormatError(f"{path}: PGM size {width}x{height} is {width * height} pixels; at most {max_pixels}")
    if not 0 < maxval <= 255:
        raise MapFormatError(f"{path}: PGM maxval {maxval} unsupported (1..255; 16-bit PGM is not a ROS map)")
    if magic == b"P5":
        start = off + 1  # exactly one whitespace byte after maxval
        raw = data[start : start + width * height]
        if len(raw) != width * height:
            raise MapFormatError(f"{path}: PGM pixel data truncated ({len(raw)} of {width * height} bytes)")
        img = np.frombuffer(raw, dtype=np.uint8).reshape(height, width)
    else:
        body = data[off:]
        lines = [ln.split(b"#", 1)[0] for ln in body.splitlines()]
        try:
            values = np.array(b" ".join(lines).split(), dtype=np.int64)
        except ValueError as exc:
            raise MapFormatError(f"{path}: P2 pixel data contains a non-integer token") from exc
        if values.size != width * height:
            raise MapFormatError(f"{path}: P2 has {values.size} pixels, header says {width * height}")
        if values.min(initial=0) < 0 or values.max(initial=0) > maxval:
            raise MapFormatError(f"{path}: P2 pixel values outside 0..{maxval}")
        img = values.reshape(height, width)
    if maxval != 255:
        # map_server reads the image with SDL_image, which scales to 8 bits as ``value * 255 / maxval`` in
        # integer arithmetic (truncated): the same, so a pixel lands in the same cell class as there
        img = img.astype(np.int32) * 255 // maxval
    return np.ascontiguousarray(img, dtype=np.uint8)


def write_pgm(path: str | FsPath, image: np.ndarray, binary: bool = True, comment: str | None = None) -> None:
    """Write an 8-bit greyscale image (row 0 = top) as P5 (``binary``) or P2."""
    img = np.asarray(image)
    if img.ndim != 2 or img.dtype != np.uint8:
        raise ValueError("write_pgm needs a 2D uint8 image")
    h, w = img.shape
    header = b"P5\n" if binary else b"P2\n"
    if comment:
        header += b"# " + comment.encode("ascii", "replace") + b"\n"
    header += f"{w} {h}\n255\n".encode()
    if binary:
        payload = img.tobytes()
    else:
        rows = [" ".join(str(int(v)) for v in row) for row in img]
        payload = ("\n".join(rows) + "\n").encode()
    FsPath(path).write_bytes(header + payload)


# ==================================================================== YAML
def _yaml_error(path: str, key: str, problem: str) -> MapFormatError:
    return MapFormatError(f"{path}: {key}: {problem}")


class MapMetadata(StrictModel):
    """The keys of a map_server YAML file (``image`` is the path as written, relative to the YAML)."""

    image: Annotated[str, StringConstraints(strict=True, min_length=1)]
    """The PGM image of the map."""
    resolution: PositiveNumber
    """Cell edge length [m]."""
    origin: tuple[Number, Number, Number]
    """``[x_m, y_m, yaw_rad]`` of the lower-left corner of the lower-left cell."""
    negate: bool = False
    """``0`` (or false): white is free; ``1`` (or true): black is free."""
    occupied_thresh: Annotated[Number, Field(ge=0.0, le=1.0)] = 0.65
    """Cells with occupancy probability above this are occupied."""
    free_thresh: Annotated[Number, Field(ge=0.0, le=1.0)] = 0.196
    """Cells with occupancy probability below this are free."""
    mode: Literal["trinary", "scale", "raw"] = "trinary"
    """How pixel values become cell values (see :func:`pixel_lut`)."""

    @field_validator("origin", mode="before")
    @classmethod
    def _three_numbers(cls, value: Any) -> Any:
        if not isinstance(value, list | tuple) or len(value) != 3:
            raise ValueError(f"expected [x_m, y_m, yaw_rad], got {value!r}")
        return value

    @field_validator("negate", mode="before")
    @classmethod
    def _zero_or_one(cls, value: Any) -> Any:
        if isinstance(value, bool):
            return value
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        raise ValueError(f"must be 0 or 1, got {value!r}")

    @field_validator("free_thresh")
    @classmethod
    def _below_occupied(cls, free: float, info: ValidationInfo) -> float:
        occ = info.data.get("occupied_thresh")
        if occ is not None and free > occ:
            raise ValueError(f"{free} is above occupied_thresh {occ}; free_thresh must be <= occupied_thresh")
        return free


def parse_map_yaml(text: str, path: str = "<map yaml>") -> dict:
    """Validate map_server YAML text; returns a dict of typed values (image path unresolved).

    Every problem is reported at once, one line each naming its key (:class:`MapMetadata`); unknown
    keys come with a "did you mean" hint.

    Raises
    ------
    MapFormatError
        Not YAML, a key given twice, unknown keys, missing required keys, wrong types or values.
    """
    import yaml

    from common.yamlio import describe_yaml_error, safe_load_unique

    try:
        doc = safe_load_unique(text)
    except yaml.YAMLError as exc:
        raise MapFormatError(f"{path}: {describe_yaml_error(exc)}") from None
    if not isinstance(doc, dict | None):
        raise MapFormatError(f"{path}: a map YAML must be a mapping with keys {', '.join(MapMetadata.model_fields)}")
    return parse(MapMetadata, doc, MapFormatError, path, "map YAML").model_dump()


def load_map(yaml_path: str | FsPath) -> OccupancyMap:
    """Load a ROS map_server map (YAML + PGM P5/P2).

    Parameters
    ----------
    yaml_path : path
        The map YAML; its ``image`` is resolved relative to the YAML's folder.

    Returns
    -------
    OccupancyMap
        Row 0 of ``grid`` is the lowest y (the image's bottom row).

    Raises
    ------
    MapFormatError
        Unreadable files, bad keys or values (the message names the key).
    """
    yaml_path = FsPath(yaml_path)
    try:
        text = yaml_path.read_text()
    except OSError as exc:
        raise MapFormatError(f"cannot read map file {yaml_path}: {exc.strerror}") from exc
    except UnicodeDecodeError:
        hint = (f"; pass the map's YAML file (the one whose 'image' names {yaml_path.name}), not the image"
                if yaml_path.suffix.lower() in (".pgm", ".pnm", ".png") else "")
        raise MapFormatError(f"map file {yaml_path} is not a ROS map YAML: it is not UTF-8 text{hint}") from None
    meta = parse_map_yaml(text, str(yaml_path))
    image_path = FsPath(meta["image"])
    if not image_path.is_absolute():
        image_path = yaml_path.parent / image_path
    if image_path.suffix.lower() not in (".pgm", ".pnm", ""):
        raise _yaml_error(
            str(yaml_path), "image", f"{image_path.name}: only PGM images are supported (convert it to .pgm)"
        )
    if not image_path.is_file():
        raise _yaml_error(str(yaml_path), "image", f"file {image_path} does not exist")
    return map_from_image(meta, read_pgm(image_path))


def map_from_image(meta: dict, img: np.ndarray) -> OccupancyMap:
    """The map of validated map YAML values (:func:`parse_map_yaml`) and its PGM image (:func:`parse_pgm`),
    as :func:`load_map` builds it from files; ``meta["image"]`` is not read."""
    lut = pixel_lut(meta["negate"], meta["occupied_thresh"], meta["free_thresh"], meta["mode"])
    grid = lut[img[::-1]]  # image row 0 is the top (max y); grid row 0 is the bottom
    return OccupancyMap(
        grid=grid,
        resolution_m=meta["resolution"],
        origin=meta["origin"],
        negate=meta["negate"],
        occupied_thresh=meta["occupied_thresh"],
        free_thresh=meta["free_thresh"],
        mode=meta["mode"],
    )


def map_to_image(occ_map: OccupancyMap) -> np.ndarray:
    """The PGM image (uint8, row 0 = top) that loads back to ``occ_map.grid`` exactly.

    Raises
    ------
    ValueError
        If a grid value cannot be produced by any pixel under the map's
        thresholds/mode (e.g. value 50 in a trinary map).
    """
    lut = pixel_lut(occ_map.negate, occ_map.occupied_thresh, occ_map.free_thresh, occ_map.mode)
    inverse = _inverse_lut(lut)
    table = np.full(256, -1, dtype=np.int16)  # index: int8 value + 128
    for value, pixel in inverse.items():
        table[value + 128] = pixel
    pixels = table[occ_map.grid.astype(np.int16) + 128]
    if (pixels < 0).any():
        bad = sorted({int(v) for v in np.unique(occ_map.grid[pixels < 0])})
        raise ValueError(
            f"grid values {bad[:10]} cannot be written in mode '{occ_map.mode}' with thresholds "
            f"free={occ_map.free_thresh}, occupied={occ_map.occupied_thresh}; use mode 'scale' or 'raw'"
        )
    return np.ascontiguousarray(pixels[::-1].astype(np.uint8))


def save_map(occ_map: OccupancyMap, yaml_path: str | FsPath, binary: bool = True) -> FsPath:
    """Save as map_server YAML + PGM (``<stem>.pgm`` beside the YAML). Returns the PGM path.

    ``load_map(save_map(m, p))`` reproduces ``m.grid`` and its metadata exactly.
    """
    yaml_path = FsPath(yaml_path)
    image = map_to_image(occ_map)
    pgm_path = yaml_path.with_suffix(".pgm")
    write_pgm(pgm_path, image, binary=binary, comment="CREATOR: abhsmc planner.maps.save_map")
    ox, oy, oyaw = occ_map.origin
    lines = [
        f"image: {pgm_path.name}",
        f"resolution: {occ_map.resolution_m!r}",
        f"origin: [{ox!r}, {oy!r}, {oyaw!r}]",
        f"negate: {int(occ_map.negate)}",
        f"occupied_thresh: {occ_map.occupied_thresh!r}",
        f"free_thresh: {occ_map.free_thresh!r}",
    ]
    if occ_map.mode != "trinary":
        lines.append(f"mode: {occ_map.mode}")
    yaml_path.write_text("\n".join(lines) + "\n")
    return pgm_path


# ======================================================== Moving AI benchmark
MOVINGAI_PASSABLE = frozenset(".GS")


def load_movingai_map(path: str | FsPath) -> np.ndarray:
    """Read a Moving AI ``.map`` (Sturtevant 2012) as ``passable[y, x]`` (bool).

    ``y`` is the file's row, counted from the **top** (the benchmark's (0, 0) is
    the top-left); passable terrain is ``.``, ``G``, ``S``. CRLF files are accepted.
    """
    path = FsPath(path)
    lines = path.read_text().replace("\r", "").split("\n")
    try:
        if not lines[0].startswith("type"):
            raise ValueError("first line must be 'type ...'")
        height = int(lines[1].split()[1]) if lines[1].startswith("height") else None
        width = int(lines[2].split()[1]) if lines[2].startswith("width") else None
        if height is None or width is None or lines[3].strip() != "map":
            raise ValueError("expected 'height H', 'width W', 'map' header lines")
    except (IndexError, ValueError) as exc:
        raise MapFormatError(f"{path}: not a Moving AI map: {exc}") from None
    rows = lines[4 : 4 + height]
    if len(rows) != height or any(len(r) != width for r in rows):
        raise MapFormatError(f"{path}: expected {height} rows of {width} characters")
    chars = np.frombuffer("".join(rows).encode("ascii"), dtype=np.uint8).reshape(height, width)
    passable = np.zeros((height, width), dtype=bool)
    for c in MOVINGAI_PASSABLE:
        passable |= chars == ord(c)
    return passable


def load_movingai_scen(path: str | FsPath) -> list[tuple]:
    """Read a Moving AI ``.scen`` (version 1) as tuples
    ``(bucket, map_basename, width, height, start_x, start_y, goal_x, goal_y, optimal_length)``.

    The map column of the 2011 files holds a path: only its basename is kept.
    """
    path = FsPath(path)
    out = []
    lines = path.read_text().replace("\r", "").split("\n")
    if not lines or not lines[0].startswith("version"):
        raise MapFormatError(f"{path}: a Moving AI scenario file starts with 'version 1'")
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        f = line.split("\t")
        if len(f) != 9:
            raise MapFormatError(f"{path}:{n}: expected 9 tab-separated fields, got {len(f)}")
        out.append((int(f[0]), FsPath(f[1]).name, int(f[2]), int(f[3]), int(f[4]), int(f[5]), int(f[6]),
                    int(f[7]), float(f[8])))
    return out
