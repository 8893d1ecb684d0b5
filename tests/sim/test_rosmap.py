"""Tests for hybridnav.sim.rosmap: ROS map_server maps (.yaml + .pgm) as Maps."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from hybridnav.sim import catalog
from hybridnav.sim.geometry import ray_segment
from hybridnav.sim.rosmap import grid_segments, load_ros_map, read_pgm, write_ros_map

RES = 0.1  # [m/cell]
ORIGIN = (-1.0, 0.5)  # [m]


def room_grid() -> np.ndarray:
    """30 rows x 40 columns (4 x 3 m): a one-cell border wall and a 10 x 10 cell block."""
    solid = np.zeros((30, 40), dtype=bool)
    solid[[0, -1], :] = True
    solid[:, [0, -1]] = True
    solid[10:20, 15:25] = True  # x in [1.5, 2.5], y in [1.0, 2.0] relative to the origin
    return solid


def write_yaml(path: Path, **fields: object) -> Path:
    doc = {"image": "map.pgm", "resolution": RES, "origin": [0.0, 0.0, 0.0], "negate": 0}
    doc.update({"occupied_thresh": 0.65, "free_thresh": 0.196})
    doc.update(fields)
    path.write_text(yaml.safe_dump({k: v for k, v in doc.items() if v is not None}))
    return path


def write_p2(path: Path, pixels: np.ndarray, maxval: int = 255) -> Path:
    """An ASCII PGM; ``pixels`` row 0 is the image's top row."""
    rows = "\n".join(" ".join(str(int(v)) for v in row) for row in pixels)
    path.write_text(f"P2\n# comment\n{pixels.shape[1]} {pixels.shape[0]}\n# another\n{maxval}\n{rows}\n")
    return path


def seg_set(segments: np.ndarray) -> set[tuple[float, ...]]:
    """Segments as direction-independent rounded tuples."""
    out = set()
    for x0, y0, x1, y1 in np.round(segments, 9):
        a, b = sorted([(x0, y0), (x1, y1)])
        out.add((*a, *b))
    return out


@pytest.fixture
def room(tmp_path: Path) -> Path:
    return write_ros_map(tmp_path / "room.yaml", room_grid(), RES, ORIGIN)


def test_round_trip(room: Path) -> None:
    m = load_ros_map(room)
    ox, oy = ORIGIN
    assert m.name == "room"
    assert m.bounds == pytest.approx((ox, oy, ox + 4.0, oy + 3.0))
    assert m.grid is not None and m.grid.resolution == RES and m.grid.origin == ORIGIN
    np.testing.assert_array_equal(m.grid.solid, room_grid())
    free = m.is_free(
        np.array([[ox + 2.0, oy + 1.5], [ox + 0.5, oy + 0.5], [ox + 2.0, oy + 2.5], [ox + 0.05, oy + 1.0]])
    )
    np.testing.assert_array_equal(free, [False, True, True, False])  # block, open, open, border wall
    assert not m.is_free(np.array([[ox + 1.4, oy + 1.5]]), clearance=0.2)[0]  # too close to the block's face


def test_segments_merged_and_on_cell_boundaries(room: Path) -> None:
    m = load_ros_map(room)
    ox, oy = ORIGIN
    s = m.segments
    assert len(s) == 8  # inner face of the border wall (4) + the block (4)
    assert np.all((s[:, 0] == s[:, 2]) | (s[:, 1] == s[:, 3]))  # axis-aligned
    cells = (s - np.array([ox, oy, ox, oy])) / RES
    np.testing.assert_allclose(cells, np.round(cells), atol=1e-9)
    block = {
        (ox + 1.5, oy + 1.0, ox + 2.5, oy + 1.0),
        (ox + 1.5, oy + 2.0, ox + 2.5, oy + 2.0),
        (ox + 1.5, oy + 1.0, ox + 1.5, oy + 2.0),
        (ox + 2.5, oy + 1.0, ox + 2.5, oy + 2.0),
    }
    inner = {
        (ox + 0.1, oy + 0.1, ox + 3.9, oy + 0.1),
        (ox + 0.1, oy + 2.9, ox + 3.9, oy + 2.9),
        (ox + 0.1, oy + 0.1, ox + 0.1, oy + 2.9),
        (ox + 3.9, oy + 0.1, ox + 3.9, oy + 2.9),
    }
    assert seg_set(s) == seg_set(np.array(sorted(block | inner)))


def test_grid_edge_is_walled_where_free() -> None:
    solid = np.zeros((3, 5), dtype=bool)
    solid[1, 2] = True  # one solid cell in the middle
    s = grid_segments(solid, 0.5, (1.0, 2.0))
    expected = {(1.0, 2.0, 3.5, 2.0), (1.0, 3.5, 3.5, 3.5), (1.0, 2.0, 1.0, 3.5), (3.5, 2.0, 3.5, 3.5)}
    expected |= {(2.0, 2.5, 2.5, 2.5), (2.0, 3.0, 2.5, 3.0), (2.0, 2.5, 2.0, 3.0), (2.5, 2.5, 2.5, 3.0)}
    assert seg_set(s) == seg_set(np.array(sorted(expected)))
    assert len(grid_segments(np.ones((4, 4), dtype=bool), 1.0)) == 0


def test_lidar_ray_hits_block_face(room: Path) -> None:
    m = load_ros_map(room)
    ox, oy = ORIGIN
    px, py = ox + 0.5, oy + 1.5  # in the open, left of the block; ray along +x
    t = min(ray_segment(px, py, 1.0, 0.0, *seg) for seg in m.segments)
    assert t == pytest.approx(1.0)  # block's left face at x = ox + 1.5


def test_maps_get_yaml(room: Path) -> None:
    a, b = load_ros_map(room), catalog.get(str(room))
    assert b.name == a.name and b.bounds == a.bounds
    np.testing.assert_array_equal(b.segments, a.segments)
    np.testing.assert_array_equal(b.grid.solid, a.grid.solid)


def test_p2_and_p5_parse_alike(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    for maxval in (255, 1000, 65535):
        pixels = rng.integers(0, maxval + 1, size=(7, 9))
        p2 = write_p2(tmp_path / f"a{maxval}.pgm", pixels, maxval)
        dtype = ">u2" if maxval > 255 else "u1"
        p5 = tmp_path / f"b{maxval}.pgm"
        p5.write_bytes(f"P5 # c\n9 7\n{maxval}\n".encode() + pixels.astype(dtype).tobytes())
        for f in (p2, p5):
            got, mv = read_pgm(f)
            assert mv == maxval
            np.testing.assert_array_equal(got, pixels)


def test_image_top_row_is_map_top(tmp_path: Path) -> None:
    pixels = np.full((4, 3), 254)
    pixels[0, 0] = 0  # top-left pixel occupied
    write_p2(tmp_path / "map.pgm", pixels)
    m = load_ros_map(write_yaml(tmp_path / "m.yaml"))
    assert m.grid.solid[3, 0] and m.grid.solid.sum() == 1
    assert not m.is_free(np.array([[0.05, 0.35]]))[0] and m.is_free(np.array([[0.05, 0.05]]))[0]


def test_negate_thresholds_and_modes(tmp_path: Path) -> None:
    pixels = np.array([[0, 128, 255]])  # black, mid grey, white
    write_p2(tmp_path / "map.pgm", pixels)

    def solid(**fields: object) -> list[bool]:
        return load_ros_map(write_yaml(tmp_path / "m.yaml", **fields)).grid.solid[0].tolist()

    assert solid() == [True, True, False]  # grey (p = 0.498) is unknown -> solid
    assert solid(negate=1) == [False, True, True]
    assert solid(free_thresh=0.6, occupied_thresh=0.9) == [True, False, False]
    assert solid(mode="scale", free_thresh=0.6, occupied_thresh=0.9) == [True, False, False]
    write_p2(tmp_path / "map.pgm", np.array([[0, 10, 50, 100, 101, 255]]))
    assert solid(mode="raw") == [False, False, True, True, True, True]  # p = v / 100; > 100 unknown


def test_png_image(tmp_path: Path) -> None:
    import matplotlib.image

    grey = np.array([[0.0, 1.0], [1.0, 1.0]])  # top-left black
    matplotlib.image.imsave(tmp_path / "map.png", grey, cmap="gray", vmin=0.0, vmax=1.0)
    m = load_ros_map(write_yaml(tmp_path / "m.yaml", image="map.png"))
    np.testing.assert_array_equal(m.grid.solid, [[False, False], [True, False]])


def test_absolute_image_path(tmp_path: Path) -> None:
    write_ros_map(tmp_path / "room.yaml", room_grid(), RES)
    (tmp_path / "sub").mkdir()
    y = write_yaml(tmp_path / "sub" / "abs.yaml", image=str(tmp_path / "room.pgm"))
    np.testing.assert_array_equal(load_ros_map(y).grid.solid, room_grid())


def test_large_map_loads_fast(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    solid = np.zeros((400, 400), dtype=bool)
    for x, y, w, h in rng.integers(0, 380, size=(60, 4)) % [380, 380, 20, 20]:
        solid[y : y + h + 1, x : x + w + 1] = True
    solid |= rng.random((400, 400)) < 0.02  # speckle
    y = write_ros_map(tmp_path / "big.yaml", solid, 0.05)
    t0 = time.perf_counter()
    m = load_ros_map(y)
    assert time.perf_counter() - t0 < 1.0
    np.testing.assert_array_equal(m.grid.solid, solid)


@pytest.mark.parametrize(
    ("fields", "field"),
    [
        ({"image": None}, "image"),
        ({"image": ""}, "image"),
        ({"resolution": None}, "resolution"),
        ({"resolution": 0}, "resolution"),
        ({"resolution": -0.05}, "resolution"),
        ({"resolution": "fine"}, "resolution"),
        ({"origin": None}, "origin"),
        ({"origin": [0.0, 0.0]}, "origin"),
        ({"origin": [0.0, "a", 0.0]}, "origin"),
        ({"origin": [0.0, 0.0, 0.5]}, "origin"),
        ({"occupied_thresh": 1.5}, "occupied_thresh"),
        ({"free_thresh": -0.1}, "free_thresh"),
        ({"free_thresh": 0.7, "occupied_thresh": 0.6}, "free_thresh"),
        ({"negate": 2}, "negate"),
        ({"mode": "fancy"}, "mode"),
    ],
)
def test_bad_yaml_fields(tmp_path: Path, fields: dict, field: str) -> None:
    write_ros_map(tmp_path / "map.yaml", room_grid(), RES)
    y = write_yaml(tmp_path / "bad.yaml", **fields)
    with pytest.raises(ValueError, match=r"bad\.yaml") as e:
        load_ros_map(y)
    assert field in str(e.value)


def test_missing_files(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"nope\.yaml"):
        load_ros_map(tmp_path / "nope.yaml")
    y = write_yaml(tmp_path / "m.yaml", image="gone.pgm")
    with pytest.raises(FileNotFoundError, match=r"m\.yaml") as e:
        load_ros_map(y)
    assert "gone.pgm" in str(e.value) and "image" in str(e.value)


@pytest.mark.parametrize(
    "content",
    [
        b"P7\n3 2\n255\n" + bytes(6),  # bad magic
        b"P5\n3 x\n255\n" + bytes(6),  # non-integer height
        b"P5\n3 2\n70000\n" + bytes(12),  # maxval too large
        b"P5\n3 2\n255\n" + bytes(5),  # truncated data
        b"P2\n3 2\n255\n0 0 0 0 0\n",  # truncated ASCII data
        b"P2\n3 2\n255\n0 0 0 0 0 300\n",  # value > maxval
        b"P5\n3 2",  # header cut short
    ],
)
def test_malformed_pgm(tmp_path: Path, content: bytes) -> None:
    (tmp_path / "map.pgm").write_bytes(content)
    y = write_yaml(tmp_path / "m.yaml")
    with pytest.raises(ValueError, match=r"m\.yaml") as e:
        load_ros_map(y)
    assert "map.pgm" in str(e.value) and "image" in str(e.value)


def test_unsupported_image_format(tmp_path: Path) -> None:
    (tmp_path / "map.bmp").write_bytes(b"BM" + bytes(40))
    y = write_yaml(tmp_path / "m.yaml", image="map.bmp")
    with pytest.raises(ValueError, match=r"m\.yaml.*'image'.*map\.bmp.*PGM.*PNG"):
        load_ros_map(y)


def test_not_a_mapping(tmp_path: Path) -> None:
    y = tmp_path / "list.yaml"
    y.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match=r"list\.yaml"):
        load_ros_map(y)


def test_write_ros_map_rejects_bad_input(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="resolution"):
        write_ros_map(tmp_path / "a.yaml", np.zeros((2, 2), dtype=bool), 0.0)
    with pytest.raises(ValueError, match="solid"):
        write_ros_map(tmp_path / "a.yaml", np.zeros(4, dtype=bool), 0.1)
