"""Global key points (paper 2.1, Fig. 4) in three readings, as per-node "role" bit masks.

A role says on which side of a key point its obstacle lies: bit ``k`` set means the
quadrant ``QUADRANTS[k]`` (``(sx, sy)`` signs) around the point holds the obstacle cell the
point is a corner of (bits 4-7, an obstacle straight E, N, W or S, are understood by the
search kernels but not produced by these readings). Cells outside the map count as blocked.

* ``"corners"``: lattice points ``(X, Y)`` (array ``(H + 1, W + 1)``) where exactly one of the
  four cells meeting there is blocked: the convex corners of the inflated obstacles
  themselves. Shortest any-angle paths bend only there (see ``improved.py``).
* ``"cells"``: free cells ``(i, j)`` (array ``(H, W)``) with a blocked diagonal neighbour
  whose two shared orthogonal neighbours are free: the cell diagonally across each convex
  corner, i.e. Fig. 4(b) keeping every blue point that marks a true corner. Their centres keep
  about 0.7 cell from the corner, and they stay in one- and two-cell passages.
* ``"paper"``: the literal Fig. 4: cells diagonal to an obstacle cell (b), minus the obstacle
  cells and every cell orthogonally adjacent to any obstacle (c, d). In passages one or two
  cells wide no cell survives, so this reading is incomplete; kept for the reproduction.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MODES", "QUADRANTS", "keypoint_roles", "update_roles", "keypoint_coords", "node_xy"]

MODES = ("cells", "corners", "paper")
# bit k -> the signs (sx, sy) of the quadrant holding the obstacle
QUADRANTS = ((1, 1), (-1, 1), (-1, -1), (1, -1))


def _padded(blocked: np.ndarray, pad: int) -> np.ndarray:
    return np.pad(np.asarray(blocked, dtype=bool), pad, constant_values=True)


def _roles_window(P: np.ndarray, mode: str) -> np.ndarray:
    """Roles from a padded window ``P`` (one ring of context cells on each side).

    For ``corners`` the result is over the lattice points between the window's cells,
    shape ``(h - 1, w - 1)``; for ``cells``/``paper`` over its inner cells, ``(h - 2, w - 2)``.
    """
    if mode == "corners":
        sw, se, nw, ne = P[:-1, :-1], P[:-1, 1:], P[1:, :-1], P[1:, 1:]
        count = sw.astype(np.uint8) + se + nw + ne
        bits = ne * np.uint8(1) + nw * np.uint8(2) + sw * np.uint8(4) + se * np.uint8(8)
        return np.where(count == 1, bits, 0).astype(np.uint8)
    c = P[1:-1, 1:-1]
    n, s, e, w = P[2:, 1:-1], P[:-2, 1:-1], P[1:-1, 2:], P[1:-1, :-2]
    ne, nw, sw, se = P[2:, 2:], P[2:, :-2], P[:-2, :-2], P[:-2, 2:]
    u8 = np.uint8
    if mode == "cells":
        bits = (
            (ne & ~n & ~e) * u8(1)
            + (nw & ~n & ~w) * u8(2)
            + (sw & ~s & ~w) * u8(4)
            + (se & ~s & ~e) * u8(8)
        )
        return np.where(c, 0, bits).astype(u8)
    if mode == "paper":
        bits = ne * u8(1) + nw * u8(2) + sw * u8(4) + se * u8(8)
        keep = ~(c | n | s | e | w)
        return np.where(keep, bits, 0).astype(u8)
    raise ValueError(f"unknown key-point mode {mode!r}; expected one of {', '.join(MODES)}")


def keypoint_roles(blocked: np.ndarray, mode: str) -> np.ndarray:
    """Role bits of every node: ``(H + 1, W + 1)`` lattice points or ``(H, W)`` cells; 0 = not key."""
    if mode not in MODES:
        raise ValueError(f"unknown key-point mode {mode!r}; expected one of {', '.join(MODES)}")
    return np.ascontiguousarray(_roles_window(_padded(blocked, 1), mode))


def update_roles(roles: np.ndarray, blocked: np.ndarray, mode: str, changed_ij: np.ndarray) -> np.ndarray:
    """Recompute ``roles`` in place around the changed cells; return the node ids touched.

    Only the 2 x 2 lattice points (corners) or 3 x 3 cells (cells, paper) around each changed
    cell can change; each changed cell gets its own small window, so cells far apart cost no
    more than the same number of cells side by side.
    """
    ch = np.unique(np.asarray(changed_ij, dtype=np.int64).reshape(-1, 2), axis=0)
    if ch.size == 0:
        return np.empty(0, dtype=np.int64)
    h, w = blocked.shape
    P = _padded(blocked, 1)
    ids = []
    for ci, cj in ch:
        if mode == "corners":  # lattice points X in [ci, ci + 1], Y in [cj, cj + 1]
            x0, x1 = max(ci, 0), min(ci + 1, w)
            y0, y1 = max(cj, 0), min(cj + 1, h)
            win = P[y0 : y1 + 2, x0 : x1 + 2]  # padded cells x0-1 .. x1
            stride = w + 1
        else:
            x0, x1 = max(ci - 1, 0), min(ci + 1, w - 1)
            y0, y1 = max(cj - 1, 0), min(cj + 1, h - 1)
            win = P[y0 : y1 + 3, x0 : x1 + 3]  # padded cells x0-1 .. x1+1
            stride = w
        roles[y0 : y1 + 1, x0 : x1 + 1] = _roles_window(win, mode)
        xs, ys = np.meshgrid(np.arange(x0, x1 + 1), np.arange(y0, y1 + 1))
        ids.append((ys * stride + xs).ravel())
    return np.unique(np.concatenate(ids))


def node_xy(node_ids: np.ndarray, shape: tuple[int, int], mode: str) -> np.ndarray:
    """Continuous position [cells] of node ids (lattice points or cell centres)."""
    ids = np.asarray(node_ids, dtype=np.int64)
    h, w = shape
    if mode == "corners":
        return np.stack([ids % (w + 1), ids // (w + 1)], axis=-1).astype(float)
    return np.stack([ids % w + 0.5, ids // w + 0.5], axis=-1)


def keypoint_coords(roles: np.ndarray, mode: str) -> np.ndarray:
    """(M, 2) float positions [cells] of the key points in ``roles``."""
    ys, xs = np.nonzero(roles)
    if mode == "corners":
        return np.stack([xs, ys], axis=-1).astype(float)
    return np.stack([xs + 0.5, ys + 0.5], axis=-1)
