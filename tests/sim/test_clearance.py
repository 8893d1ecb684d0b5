"""Clearance grids, grid paths and components (hybridnav.sim.clearance)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybridnav.sim import maps
from hybridnav.sim.clearance import ClearanceGrid, grid_path, label_components


@pytest.fixture(scope="module")
def station() -> maps.Map:
    return maps.station()


def test_clearance_grid_agrees_with_map_is_free(station):
    grid = ClearanceGrid.from_map(station, 0.05, 1.0)
    rng = np.random.default_rng(0)
    i = rng.integers(0, grid.shape[0], 5000)
    j = rng.integers(0, grid.shape[1], 5000)
    centres = grid.centres(i, j)
    for clearance in (0.05, 0.3, 0.45, 0.9):
        np.testing.assert_array_equal(grid.distance[i, j] >= clearance, station.is_free(centres, clearance))
    # The mask is conservative: any point of a free cell is free with the clearance.
    mask = grid.free_mask(0.45)
    points = rng.uniform((0, 0), (30, 20), size=(20000, 2))
    pi, pj = grid.cells(points)
    assert station.is_free(points[mask[pi, pj]], 0.45).all()


def test_grid_path_is_shortest_in_an_open_grid_and_avoids_a_wall():
    mask = np.ones((20, 30), dtype=bool)
    path = grid_path(mask, 0, 0, 5, 12)
    # Octile distance: 5 diagonal + 7 straight steps, 13 cells.
    assert len(path) == 13 and tuple(path[0]) == (0, 0) and tuple(path[-1]) == (5, 12)
    steps = np.abs(np.diff(path, axis=0))
    assert steps.max() == 1 and np.all(steps.sum(axis=1) >= 1)
    length = np.sum(np.where(steps.sum(axis=1) == 2, math.sqrt(2), 1.0))
    assert length == pytest.approx(5 * math.sqrt(2) + 7)
    # A wall at column 15 with one gap at row 18: the path goes through the gap.
    mask[:, 15] = False
    mask[18, 15] = True
    path = grid_path(mask, 2, 2, 2, 28)
    assert len(path) and mask[path[:, 0], path[:, 1]].all()
    crossing = path[path[:, 1] == 15]
    assert np.all(crossing[:, 0] == 18)


def test_grid_path_refuses_blocked_ends_and_disconnected_cells():
    mask = np.ones((10, 10), dtype=bool)
    mask[:, 5] = False
    assert grid_path(mask, 0, 0, 0, 9).shape == (0, 2)
    assert grid_path(mask, 0, 5, 0, 0).shape == (0, 2)
    # No corner cutting: a diagonal step between two blocked cells is refused.
    diag = np.array([[True, False], [False, True]])
    assert grid_path(diag, 0, 0, 1, 1).shape == (0, 2)


def test_label_components_counts_8_connected_regions():
    mask = np.zeros((6, 6), dtype=bool)
    mask[0, 0] = mask[1, 1] = True  # diagonal neighbours: one component
    mask[4:, 4:] = True
    mask[0, 5] = True
    labels = label_components(mask)
    assert labels.max() == 3
    assert labels[0, 0] == labels[1, 1] != 0
    assert len({labels[0, 0], labels[5, 5], labels[0, 5]}) == 3
    assert np.all((labels == 0) == ~mask)
