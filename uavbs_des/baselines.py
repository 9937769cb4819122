"""The pure parts of the paper's three centralised baselines (no SimPy).

* **ES**, exhaustive search: every combination of ``n`` distinct candidate positions of a coarse
  grid (:func:`es_candidates`, :func:`es_combinations`) is flown to and measured; the UAVs go
  from one combination to the nearest one not yet measured (:func:`next_combination`).
* **IS**, iterative search (after Mozaffari et al., IEEE TWC 2017): alternate the association of
  the devices to the UAVs (strongest signal) with a per-UAV location update -- the centroid of
  its cell, at the lowest altitude (:func:`is_update`) -- until the objective, the number of
  devices served (:func:`served_count`), stops improving.
* **CQL**, cluster-based Q-learning (after Liu et al., IEEE TVT 2019): k-means clusters of the
  devices (:func:`kmeans`, scikit-learn), one UAV per cluster (:func:`match`), and an
  independent Q-learner per UAV whose state is its 3-D position (a
  :class:`~uavbs_des.qlearning.DQLSIPolicy` on a position-only state space).

The SimPy side -- the controller, its messages and the commanded UAV policies -- is
:mod:`actors.controller`.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from uavbs_des.channel import RadioParams, associate, received_power
from uavbs_des.policy import ACTION_UNIT, STATIONARY

#: Methods that are centralised baselines (``method`` other than ``dqlsi``).
BASELINES = ("cql", "is", "es")
#: Largest fleet for which :func:`assign` tries every permutation (6! = 720).
_EXHAUSTIVE_ASSIGN = 6


class MissingExtra(RuntimeError):
    """An optional dependency of a baseline is not installed."""


def need_sklearn():
    """The ``sklearn.cluster`` module; raises :class:`MissingExtra` with the install hint."""
    try:
        from sklearn import cluster
    except ImportError:  # pragma: no cover - depends on the installation
        raise MissingExtra("needs scikit-learn: pip install 'uavbs-des[baselines]'") from None
    return cluster


# --- moving one lattice step at a time ----------------------------------------------------


def step_toward(
    position_m: np.ndarray,
    target_m: np.ndarray,
    horizontal_step_m: float,
    vertical_step_m: float,
    lower_m: np.ndarray,
    upper_m: np.ndarray,
) -> int:
    """The one of the seven actions that brings a UAV closest to a target.

    Args:
        position_m: (x, y, h) now (m).
        target_m: (x, y, h) commanded (m).
        horizontal_step_m, vertical_step_m: Length of a horizontal / vertical move (m).
        lower_m, upper_m: Corners of the flight box (m); moves are clipped to it, as the UAV
            actor does.

    Returns:
        Index into :data:`uavbs_des.policy.ACTIONS`; ``stationary`` when no move brings the UAV
        closer (it is within half a step of the target on every axis): it has arrived. Ties go
        to the first action in the order of the actions.
    """
    steps = np.array([horizontal_step_m, horizontal_step_m, vertical_step_m])
    moved = np.clip(position_m + ACTION_UNIT * steps, lower_m, upper_m)
    dist = np.sqrt(((moved - target_m) ** 2).sum(axis=1))
    here = math.dist(position_m, target_m)
    best = int(np.argmin(dist))
    return best if dist[best] < here - 1e-9 else STATIONARY


# --- assignment of UAVs to positions ------------------------------------------------------


def assign(current_m: np.ndarray, targets_m: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Which UAV goes to which target, so that the longest flight is shortest.

    Args:
        current_m: (n, 3) positions of the UAVs (m).
        targets_m: (n, 3) positions to occupy (m).

    Returns:
        (order, longest, total): UAV ``i`` goes to ``targets_m[order[i]]``; the longest and the
        summed flight distance (m). Exact (every permutation, ties to the smaller total, then
        to the first permutation) up to 6 UAVs; greedy by increasing distance beyond.
    """
    n = len(current_m)
    d = np.sqrt(((current_m[:, None, :] - targets_m[None, :, :]) ** 2).sum(axis=2))
    if n <= _EXHAUSTIVE_ASSIGN:
        perms = np.array(list(itertools.permutations(range(n))), dtype=np.int64).reshape(-1, n)
        cost = d[np.arange(n)[None, :], perms]  # (P, n)
        longest, total = cost.max(axis=1), cost.sum(axis=1)
        best = int(np.lexsort((total, longest))[0])
        return perms[best], float(longest[best]), float(total[best])
    order = np.full(n, -1, dtype=np.int64)
    taken = np.zeros(n, dtype=bool)
    for flat in np.argsort(d, axis=None, kind="stable"):
        i, t = divmod(int(flat), n)
        if order[i] < 0 and not taken[t]:
            order[i], taken[t] = t, True
    cost = d[np.arange(n), order]
    return order, float(cost.max()), float(cost.sum())


# --- ES -----------------------------------------------------------------------------------


def es_candidates(width_m: float, height_m: float, per_side: int, altitude_m: float) -> np.ndarray:
    """Candidate positions of ES: the centres of a ``per_side`` x ``per_side`` grid of the area
    at one altitude, shape (per_side^2, 3) in m, row by row from the south-west corner."""
    cx = (np.arange(per_side) + 0.5) * (width_m / per_side)
    cy = (np.arange(per_side) + 0.5) * (height_m / per_side)
    return np.array([[x, y, altitude_m] for y in cy for x in cx], dtype=float)


def es_combinations(n_candidates: int, n_uavs: int) -> np.ndarray:
    """Every set of ``n_uavs`` distinct candidates (indices, lexicographic), shape (C, n_uavs).

    Two UAVs at one point never serve more than one UAV there, so positions are distinct, and
    UAVs are interchangeable, so order does not matter: C = binomial(n_candidates, n_uavs).
    """
    combos = list(itertools.combinations(range(n_candidates), n_uavs))
    return np.array(combos, dtype=np.int64).reshape(len(combos), n_uavs)


def next_combination(
    current_m: np.ndarray, candidates_m: np.ndarray, combos: np.ndarray, measured: np.ndarray
) -> tuple[int, np.ndarray] | None:
    """The combination not yet measured that the UAVs reach soonest from where they are.

    Args:
        current_m: (n, 3) positions of the UAVs now (m).
        candidates_m: (M, 3) candidate positions (m).
        combos: (C, n) candidate indices of every combination.
        measured: (C,) booleans, True for the combinations already measured.

    Returns:
        (index of the combination, (n, 3) target of each UAV), or None when every combination
        has been measured. The UAVs fly at once, so the time of a move is the longest flight;
        ties go to the smaller total flight, then to the first combination.
    """
    todo = np.flatnonzero(~measured)
    if len(todo) == 0:
        return None
    best_key, best = None, None
    for c in todo.tolist():
        targets = candidates_m[combos[c]]
        order, longest, total = assign(current_m, targets)
        key = (round(longest, 6), round(total, 6))
        if best_key is None or key < best_key:
            best_key, best = key, (c, targets[order])
    return best


# --- IS -----------------------------------------------------------------------------------


def served_count(device_xy: np.ndarray, uav_xyz: np.ndarray, radio: RadioParams) -> int:
    """The objective of IS and the value of an ES combination: devices served (Eq. 1-2)."""
    return int(np.count_nonzero(associate(device_xy, uav_xyz, radio) >= 0))


def is_update(device_xy: np.ndarray, uav_xyz: np.ndarray, radio: RadioParams, altitude_m: float) -> np.ndarray:
    """One association + location update of IS.

    Every device joins the cell of the UAV whose signal is strongest (whether or not it reaches
    gamma_th: this is the partition of the area, not the service), and every UAV moves to the
    centroid of its cell -- the point of least summed squared distance to its devices, which
    for alpha = 2 is where its devices' path loss is least on the whole -- at ``altitude_m``.
    A UAV whose cell is empty stays where it is.

    Args:
        device_xy: (M, 2) device positions (m), as last scanned.
        uav_xyz: (n, 3) UAV positions (m).
        radio: The channel.
        altitude_m: Altitude of the new positions (m).

    Returns:
        (n, 3) new positions (m).
    """
    out = np.array(uav_xyz, dtype=float, copy=True)
    if len(device_xy) == 0 or len(uav_xyz) == 0:
        return out
    cell = received_power(device_xy, uav_xyz, radio).argmax(axis=1)
    for j in range(len(uav_xyz)):
        mine = device_xy[cell == j]
        if len(mine):
            out[j, :2] = mine.mean(axis=0)
            out[j, 2] = altitude_m
    return out


# --- CQL ----------------------------------------------------------------------------------


_THREADPOOLS = None


def _threadpools():
    """threadpoolctl's controller (a dependency of scikit-learn), made once: making it scans
    every loaded library, which costs more than a small clustering."""
    global _THREADPOOLS
    if _THREADPOOLS is None:
        from threadpoolctl import ThreadpoolController

        _THREADPOOLS = ThreadpoolController()
    return _THREADPOOLS


def kmeans(device_xy: np.ndarray, k: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """k-means clusters of the devices (scikit-learn's :class:`~sklearn.cluster.KMeans`).

    Args:
        device_xy: (M, 2) positions (m), M >= 1.
        k: Number of clusters; at most M are made.
        seed: ``random_state`` of the k-means++ initialisation.

    Returns:
        (centroids (k', 2) in m, label of every device in [0, k')), k' = min(k, M).

    Raises:
        MissingExtra: scikit-learn is not installed.
    """
    cluster = need_sklearn()
    k = min(k, len(device_xy))
    # One thread: on a few hundred points OpenMP's start-up costs ~100x the clustering itself.
    with _threadpools().limit(limits=1):
        km = cluster.KMeans(n_clusters=k, n_init=4, random_state=seed).fit(device_xy)
    return km.cluster_centers_, km.labels_.astype(np.int64)


def match(uav_xy: np.ndarray, centroids_xy: np.ndarray) -> np.ndarray:
    """One cluster per UAV: UAV ``i`` takes cluster ``out[i]`` (-1 if there are fewer clusters
    than UAVs), so that the longest flight to a centroid is shortest (see :func:`assign`).

    When the numbers differ, every subset of the larger side is tried (up to 5000 of them).
    """
    n, k = len(uav_xy), len(centroids_xy)
    out = np.full(n, -1, dtype=np.int64)
    if k == 0 or n == 0:
        return out
    m = min(n, k)
    uav_subsets = itertools.combinations(range(n), m) if n > m else [tuple(range(n))]
    best = None
    for us in itertools.islice(uav_subsets, 5000):
        cl_subsets = itertools.combinations(range(k), m) if k > m else [tuple(range(k))]
        for cs in itertools.islice(cl_subsets, 5000):
            order, longest, total = assign(_pad(uav_xy[list(us)]), _pad(centroids_xy[list(cs)]))
            key = (round(longest, 6), round(total, 6))
            if best is None or key < best[0]:
                best = (key, us, np.array(cs)[order])
    _, us, cl = best
    out[list(us)] = cl
    return out


def _pad(xy: np.ndarray) -> np.ndarray:
    return np.column_stack([xy, np.zeros(len(xy))])


def cluster_reward(served_now: int, served_before: int) -> float:
    """CQL's reward: +1 if the UAV serves more of its cluster than before, 0 if as many, else -1."""
    return 1.0 if served_now > served_before else (0.0 if served_now == served_before else -1.0)
