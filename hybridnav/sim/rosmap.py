"""ROS ``map_server`` maps: a ``.yaml`` file plus an occupancy image (``.pgm``, or ``.png``).

:func:`load_ros_map` turns such a map into a :class:`~hybridnav.sim.maps.Map`
whose wall segments outline every solid region (for the lidar and the
pedestrians' wall forces) and whose :class:`~hybridnav.sim.maps.OccupancyGrid`
tells solid from free space. :func:`write_ros_map` exports a boolean grid as a
``.yaml`` + ``.pgm`` pair.

YAML fields (ROS ``map_server`` / Nav2 spec):

* ``image``: image path, relative to the yaml's folder or absolute (required);
* ``resolution``: cell size [m/pixel], > 0 (required);
* ``origin``: ``[x, y, yaw]`` [m, m, rad], world pose of the lower-left pixel;
  ``yaw`` must be 0 (rotated maps are not supported) (required);
* ``negate``: 0 or 1 (default 0);
* ``occupied_thresh``, ``free_thresh``: in ``[0, 1]`` with free < occupied
  (defaults 0.65 and 0.25, as in Nav2);
* ``mode``: ``trinary`` (default) or ``scale`` (treated alike), or ``raw``
  (pixel values are occupancy percentages 0..100; larger values are unknown).
"""

from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path

import numpy as np
import yaml

from hybridnav.sim.maps import Map, OccupancyGrid

__all__ = ["grid_segments", "load_ros_map", "map_digest", "read_pgm", "write_ros_map"]

_MODES = ("trinary", "scale", "raw")
_WS = b" \t\n\r\v\f"


def read_pgm(path: str | Path) -> tuple[np.ndarray, int]:
    """Read a binary (P5) or ASCII (P2) PGM image.

    Returns:
        ``(pixels, maxval)``: pixels ``(H, W)`` as int64, row 0 the top row of
        the image, and the maximum grey value (1..65535).
    """
    path = Path(path)
    data = path.read_bytes()
    magic = data[:2]
    if magic not in (b"P2", b"P5"):
        raise ValueError(f"{path}: malformed PGM header: magic number must be P2 or P5, got {magic!r}")
    pos, fields = 2, []
    while len(fields) < 3:
        while pos < len(data) and data[pos] in _WS:
            pos += 1
        if pos < len(data) and data[pos : pos + 1] == b"#":
            end = data.find(b"\n", pos)
            pos = len(data) if end < 0 else end + 1
            continue
        start = pos
        while pos < len(data) and data[pos] not in _WS and data[pos : pos + 1] != b"#":
            pos += 1
        token = data[start:pos]
        if not token.isdigit():
            raise ValueError(
                f"{path}: malformed PGM header: width, height and maxval must be positive integers, got {token!r}"
            )
        fields.append(int(token))
    width, height, maxval = fields
    if width <= 0 or height <= 0 or not 0 < maxval <= 65535:
        raise ValueError(
            f"{path}: malformed PGM header: need width, height > 0 and 0 < maxval <= 65535, "
            f"got {width} x {height}, maxval {maxval}"
        )
    n = width * height
    if magic == b"P5":
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        body = data[pos + 1 : pos + 1 + n * dtype.itemsize]  # exactly one whitespace after maxval
        if len(body) < n * dtype.itemsize:
            raise ValueError(f"{path}: truncated PGM data: need {n * dtype.itemsize} bytes, got {len(body)}")
        pixels = np.frombuffer(body, dtype=dtype).astype(np.int64)
    else:
        text = re.sub(rb"#[^\n]*", b" ", data[pos:])
        try:
            pixels = np.array(text.split(), dtype=np.int64)
        except ValueError:
            raise ValueError(f"{path}: malformed P2 PGM data: pixel values must be integers") from None
        if len(pixels) < n:
            raise ValueError(f"{path}: truncated PGM data: need {n} pixel values, got {len(pixels)}")
        pixels = pixels[:n]
    if pixels.min() < 0 or pixels.max() > maxval:
        raise ValueError(f"{path}: PGM pixel values must be in 0..{maxval} (maxval)")
    return pixels.reshape(height, width), maxval


def _read_image(image: Path, yaml_path: Path) -> tuple[np.ndarray, int]:
    """Grey values ``(H, W)`` (row 0 = top) and their maximum, from a PGM or PNG file."""
    if not image.is_file():
        raise FileNotFoundError(f"{yaml_path}: field 'image': image file {str(image)!r} not found")
    if image.suffix.lower() == ".png":
        import matplotlib.image

        img = np.asarray(matplotlib.image.imread(image), dtype=float)  # floats in [0, 1]
        if img.ndim == 3:  # map_server averages the colour channels and ignores alpha
            img = img[..., :3].mean(axis=-1) if img.shape[-1] >= 3 else img[..., 0]
        return np.rint(img * 255).astype(np.int64), 255
    with open(image, "rb") as f:
        magic = f.read(2)
    if magic not in (b"P2", b"P5"):
        raise ValueError(
            f"{yaml_path}: field 'image': unsupported image format {str(image)!r}; "
            "supported: PGM (P2 or P5, .pgm) and PNG (.png)"
        )
    try:
        return read_pgm(image)
    except ValueError as e:
        raise ValueError(f"{yaml_path}: field 'image': {e}") from None


def _number(doc: dict, key: str, where: Path, default: float | None = None) -> float:
    """Field ``key`` of a map yaml as a finite float; a numeric string counts as its number.

    PyYAML reads YAML 1.1, where ``5e-2`` (an exponent without a dot) is a
    string, not a float; map files written for other parsers use it.
    """
    value = doc.get(key, default)
    if value is None:
        raise ValueError(f"{where}: field {key!r} is missing")
    number = value
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            pass
    if isinstance(number, bool) or not isinstance(number, (int, float)) or not math.isfinite(number):
        raise ValueError(f"{where}: field {key!r} must be a finite number, got {value!r}")
    return float(number)


def _read_yaml(path: Path) -> dict:
    """A map yaml file's fields (a mapping), or the error saying what is wrong with it."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: ROS map yaml file not found")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML: {e}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: must be a YAML mapping with fields image, resolution, origin, ...")
    return doc


def _image_path(doc: dict, path: Path) -> Path:
    """The image file named by field ``image`` of the yaml ``path``: absolute, or relative to the yaml's folder."""
    image = doc.get("image")
    if not isinstance(image, str) or not image.strip():
        raise ValueError(f"{path}: field 'image' must be a non-empty path to a PGM/PNG file, got {image!r}")
    image_path = Path(image).expanduser()
    return image_path if image_path.is_absolute() else path.parent / image_path


def map_digest(path: str | Path) -> str:
    """SHA-256 (hex) of a ROS map's contents: its yaml file and the image file it names, byte for byte.

    Two maps with equal digests load to the same :class:`Map`; the benchmark's
    protocol hash includes it, so that a rewritten map is a different protocol.

    Raises:
        FileNotFoundError: the yaml or the image file does not exist.
        ValueError: the yaml is not a mapping with an ``image`` field.
    """
    path = Path(path)
    files = (path, _image_path(_read_yaml(path), path))
    digest = hashlib.sha256()
    for f in files:
        if not f.is_file():
            raise FileNotFoundError(f"{path}: field 'image': image file {str(f)!r} not found")
        data = f.read_bytes()
        digest.update(len(data).to_bytes(8, "little") + data)  # the length: no two file pairs hash alike
    return digest.hexdigest()


def grid_segments(solid: np.ndarray, resolution: float, origin: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The solid/free boundary of a grid as merged axis-aligned segments ``(M, 4)`` [m].

    ``solid`` is ``(H, W)`` with row 0 the bottom row; outside the grid counts
    as solid, so free cells on the grid's edge are walled in. Collinear
    adjacent cell edges are merged into one segment (a straight wall face is
    one segment).
    """
    s = np.pad(np.asarray(solid, dtype=bool), 1, constant_values=True)
    horizontal = s[:-1, 1:-1] != s[1:, 1:-1]  # (H+1, W): edge at y = i, x in [j, j+1]
    vertical = s[1:-1, :-1] != s[1:-1, 1:]  # (H, W+1): edge at x = j, y in [i, i+1]

    def runs(edges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Maximal runs of True along axis 1: (line index, start, end) in cells."""
        d = np.diff(np.pad(edges, ((0, 0), (1, 1))).astype(np.int8), axis=1)
        line, start = np.nonzero(d == 1)
        _, end = np.nonzero(d == -1)
        return line.astype(float), start.astype(float), end.astype(float)

    y, x0, x1 = runs(horizontal)
    x, y0, y1 = runs(vertical.T)
    cells = np.vstack([np.column_stack([x0, y, x1, y]), np.column_stack([x, y0, x, y1])])
    return cells * resolution + np.array([origin[0], origin[1], origin[0], origin[1]], dtype=float)


def load_ros_map(path: str | Path) -> Map:
    """Load a ROS ``map_server`` map (``.yaml`` + image) as a :class:`Map`.

    A pixel's occupancy is ``p = (maxval - v) / maxval`` (``v / maxval`` if
    ``negate``; ``v / 100`` in ``raw`` mode): occupied if
    ``p > occupied_thresh``, free if ``p < free_thresh``, else unknown.
    **Unknown cells are treated as solid** (only known-free space is walkable
    and seen through). The image's top row is the map's top (largest y).

    Returns:
        a map named after the yaml file's stem, with ``bounds`` the grid's
        extent [m], ``segments`` the merged solid/free boundary (including the
        grid's outer edge next to free cells) and ``grid`` the occupancy grid.

    Raises:
        FileNotFoundError: the yaml or the image file does not exist.
        ValueError: a field is missing or invalid, or the image is malformed.
    """
    path = Path(path)
    doc = _read_yaml(path)
    image_path = _image_path(doc, path)
    resolution = _number(doc, "resolution", path)
    if resolution <= 0:
        raise ValueError(f"{path}: field 'resolution' must be > 0 [m/pixel], got {resolution}")
    origin = doc.get("origin")
    if not isinstance(origin, (list, tuple)) or len(origin) != 3:
        raise ValueError(f"{path}: field 'origin' must be a list [x, y, yaw] of 3 numbers, got {origin!r}")
    ox, oy, yaw = (_number({"origin": v}, "origin", path) for v in origin)
    if abs(yaw) > 1e-9:
        raise ValueError(f"{path}: field 'origin': yaw must be 0 (rotated maps are not supported), got {yaw}")
    negate = doc.get("negate", 0)
    if negate not in (0, 1):  # also True/False
        raise ValueError(f"{path}: field 'negate' must be 0 or 1, got {negate!r}")
    occ = _number(doc, "occupied_thresh", path, 0.65)
    free = _number(doc, "free_thresh", path, 0.25)
    if not (0.0 <= free < occ <= 1.0):
        raise ValueError(
            f"{path}: fields 'free_thresh' and 'occupied_thresh' must satisfy 0 <= free_thresh < "
            f"occupied_thresh <= 1, got free_thresh={free}, occupied_thresh={occ}"
        )
    mode = doc.get("mode", "trinary")
    if mode not in _MODES:
        raise ValueError(f"{path}: field 'mode' must be one of {list(_MODES)}, got {mode!r}")

    pixels, maxval = _read_image(image_path, path)
    if mode == "raw":
        p = np.where(pixels <= 100, pixels / 100.0, np.nan)  # > 100: unknown
    else:
        p = pixels / maxval if negate else (maxval - pixels) / maxval
    solid = ~(p < free)[::-1]  # unknown (NaN or between thresholds) and occupied are solid; row 0 = bottom
    solid = np.ascontiguousarray(solid)
    h, w = solid.shape
    return Map(
        name=path.stem,
        bounds=(ox, oy, ox + w * resolution, oy + h * resolution),
        segments=grid_segments(solid, resolution, (ox, oy)),
        grid=OccupancyGrid(solid, resolution, (ox, oy)),
    )


def write_ros_map(
    path_yaml: str | Path, solid: np.ndarray, resolution: float, origin: tuple[float, float] = (0.0, 0.0)
) -> Path:
    """Write ``solid`` ``(H, W)`` (row 0 = bottom) as ``<stem>.yaml`` + ``<stem>.pgm`` (P5).

    Solid cells are written 0 (black), free cells 254, as ``map_saver`` does;
    ``resolution`` [m/cell], ``origin`` [m] of the lower-left cell corner.
    Returns the yaml path.
    """
    path_yaml = Path(path_yaml)
    grid = np.asarray(solid, dtype=bool)
    if grid.ndim != 2 or grid.size == 0:
        raise ValueError(f"write_ros_map: solid must be a non-empty 2D array, got shape {grid.shape}")
    if not resolution > 0:
        raise ValueError(f"write_ros_map: resolution must be > 0 [m/cell], got {resolution}")
    pgm = path_yaml.with_suffix(".pgm")
    h, w = grid.shape
    pixels = np.where(grid[::-1], 0, 254).astype(np.uint8)
    pgm.write_bytes(f"P5\n# hybridnav\n{w} {h}\n255\n".encode() + pixels.tobytes())
    meta = {
        "image": pgm.name,
        "resolution": float(resolution),
        "origin": [float(origin[0]), float(origin[1]), 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "mode": "trinary",
    }
    path_yaml.write_text(yaml.safe_dump(meta, sort_keys=False))
    return path_yaml
