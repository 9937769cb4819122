"""Initial placement of ground devices in a width x height area (m)."""

from __future__ import annotations

import numpy as np

PLACEMENTS = ("uniform", "quadrants", "clusters")


def place_devices(
    rng: np.random.Generator,
    count: int,
    width_m: float,
    height_m: float,
    kind: str,
    quadrant_weights: list[float] | None = None,
    clusters: int = 4,
    cluster_sigma_m: float = 100.0,
) -> np.ndarray:
    """Draw ``count`` device positions (m), shape (count, 2).

    Args:
        rng: The placement's own random stream.
        count: Number of devices.
        width_m: Area width (m).
        height_m: Area height (m).
        kind: ``uniform`` (even); ``quadrants`` (uneven: each device falls in a quadrant with
            probability proportional to ``quadrant_weights``, ordered SW, SE, NW, NE, uniform
            within it); ``clusters`` (hot spots: ``clusters`` centres uniform in the inner
            80 % of the area, devices Gaussian around them with ``cluster_sigma_m``, clipped
            to the area).
        quadrant_weights: Four non-negative weights, for ``quadrants``.
        clusters: Number of hot spots, for ``clusters``.
        cluster_sigma_m: Standard deviation (m) of each hot spot, for ``clusters``.
    """
    size = np.array([width_m, height_m])
    if kind == "uniform":
        return rng.uniform(0.0, 1.0, (count, 2)) * size
    if kind == "quadrants":
        w = np.asarray(quadrant_weights if quadrant_weights is not None else [1, 1, 1, 1], float)
        q = rng.choice(4, size=count, p=w / w.sum())
        corner = np.column_stack([q % 2, q // 2]) * (size / 2)
        return corner + rng.uniform(0.0, 1.0, (count, 2)) * (size / 2)
    if kind == "clusters":
        centres = (0.1 + 0.8 * rng.uniform(0.0, 1.0, (clusters, 2))) * size
        which = rng.integers(0, clusters, count)
        pts = centres[which] + rng.normal(0.0, cluster_sigma_m, (count, 2))
        return np.clip(pts, 0.0, size)
    raise ValueError(f"unknown placement {kind!r}; allowed: {', '.join(PLACEMENTS)}")
