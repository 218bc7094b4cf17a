"""Where the team starts: the largest region a robot fits in, random starts in it, or checked given ones."""

from __future__ import annotations

import numpy as np

from tbde.world.types import PlacementError


def start_region(n_labels: int, labels: np.ndarray, n: int, map_name: str, radius_m: float) -> np.ndarray:
    """Flat cells of the largest connected region where a robot fits (``labels``: 4-connected regions)."""
    if n_labels <= 1:
        raise PlacementError(
            f"map '{map_name}' has no free cell with clearance robot_radius_m="
            f"{radius_m}; reduce the radius or use a map with more free space"
        )
    counts = np.bincount(labels.ravel())[1:]
    region = np.flatnonzero(labels.ravel() == 1 + int(np.argmax(counts)))
    if region.size < n:
        raise PlacementError(f"map '{map_name}' has room for {region.size} robots, n_robots={n} asked")
    return region


def draw_starts(rng: np.random.Generator, region: np.ndarray, n: int, w: int, spread_m: float | None,
                resolution: float, map_name: str) -> np.ndarray:
    """Distinct random start cells: anywhere in the region, or within ``spread_m`` of one random cell."""
    if spread_m is None:
        return rng.choice(region, size=n, replace=False)
    radius = spread_m / resolution
    for _ in range(100):
        centre = int(rng.choice(region))
        dr = region // w - centre // w
        dc = region % w - centre % w
        near = region[dr * dr + dc * dc <= radius * radius]
        if near.size >= n:
            return rng.choice(near, size=n, replace=False)
    raise PlacementError(f"start_spread_m={spread_m} leaves no room for {n} robots around any cell of "
                         f"map '{map_name}'; allow a larger spread")


def check_starts(starts, n: int, truth: np.ndarray, trav: np.ndarray, labels: np.ndarray,
                 radius_m: float) -> np.ndarray:
    """Flat cells of given (row, col) starts: inside the map, not in or too near an obstacle, one region."""
    h, w = truth.shape
    cells = np.asarray(starts)
    if cells.shape != (n, 2):
        raise PlacementError(f"starts must be {n} (row, col) pairs, got shape {cells.shape}")
    for i, (r, c) in enumerate(cells):
        if not (0 <= r < h and 0 <= c < w):
            raise PlacementError(f"starts[{i}] = ({r}, {c}) is outside the {h}x{w} map")
        if truth[r, c]:
            raise PlacementError(f"starts[{i}] = ({r}, {c}) is inside an obstacle")
        if not trav[r, c]:
            raise PlacementError(
                f"starts[{i}] = ({r}, {c}) is closer than robot_radius_m={radius_m} to an obstacle"
            )
    flat = cells[:, 0] * w + cells[:, 1]
    if len(set(labels.ravel()[flat].tolist())) > 1:
        raise PlacementError("starts must lie in one connected free region")
    return flat.astype(np.int64)
