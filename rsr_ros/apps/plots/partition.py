"""The simplex partition picture (paper Fig. 3): S_i dark, dominance regions T_i light.

Only for n = 3.  A polytope {p : H p <= b} ∩ P is written in the 2-D coordinates
x = (q_1, q_2) (q_3 = 1 − q_1 − q_2) and its vertices come from
``scipy.spatial.HalfspaceIntersection`` with a Chebyshev-centre interior point; empty
and lower-dimensional (segment / point) pieces are handled by vertex enumeration.
"""
from __future__ import annotations

import itertools

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection

from rsr_ros.core.polytopes import halfspaces, MEMBERSHIP_TOL
from rsr_ros.errors import UsageError

#: A Chebyshev radius below this means the piece has no 2-D interior.
INTERIOR_TOL = 1e-9
#: Rows with a normal shorter than this are constant rows (the k = i zero row).
ZERO_ROW_TOL = 1e-12
#: Corners of the drawn triangle for e_1, e_2, e_3.
TRIANGLE = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, np.sqrt(3) / 2]])


def _planar(H, b):
    """{H p <= b} ∩ P as {A x <= c} in x = (q1, q2), simplex rows included."""
    H, b = np.asarray(H, float), np.asarray(b, float)
    if H.shape[1] != 3:
        raise UsageError(f'the partition picture needs n = 3, got n = {H.shape[1]}')
    A = H[:, :2] - H[:, 2:3]
    c = b - H[:, 2]
    A = np.vstack([A, [[-1, 0], [0, -1], [1, 1]]])
    c = np.concatenate([c, [0, 0, 1]])
    norms = np.linalg.norm(A, axis=1)
    const = norms < ZERO_ROW_TOL
    if np.any(c[const] < -MEMBERSHIP_TOL):
        return None, None                                # a constant row 0 <= c fails
    return A[~const] / norms[~const, None], c[~const] / norms[~const]


def polygon(H, b) -> np.ndarray:
    """Vertices (k×3, as distributions, counter-clockwise) of {H p <= b} ∩ P; k may be 0–2."""
    A, c = _planar(H, b)
    if A is None:
        return np.empty((0, 3))
    # Chebyshev centre: max r s.t. A x + r <= c (rows are unit normals)
    res = linprog([0, 0, -1], A_ub=np.hstack([A, np.ones((len(A), 1))]), b_ub=c,
                  bounds=[(None, None), (None, None), (None, None)], method='highs')
    if res.status != 0 or res.x[2] < -MEMBERSHIP_TOL:
        return np.empty((0, 3))
    if res.x[2] > INTERIOR_TOL:
        hs = HalfspaceIntersection(np.hstack([A, -c[:, None]]), res.x[:2])
        X = hs.intersections
    else:                                                # segment or point: enumerate
        X = []
        for i, j in itertools.combinations(range(len(A)), 2):
            M = A[[i, j]]
            if abs(np.linalg.det(M)) < ZERO_ROW_TOL:
                continue
            x = np.linalg.solve(M, c[[i, j]])
            if np.all(A @ x <= c + 1e-7):
                X.append(x)
        X = np.array(X).reshape(-1, 2)
    X = np.unique(np.round(X, 10), axis=0)
    if len(X) > 2:
        centre = X.mean(axis=0)
        X = X[np.argsort(np.arctan2(X[:, 1] - centre[1], X[:, 0] - centre[0]))]
    return np.column_stack([X, 1.0 - X.sum(axis=1)])


def to_triangle(p) -> np.ndarray:
    """Distributions (…×3) → points of the drawn equilateral triangle."""
    return np.asarray(p, float) @ TRIANGLE


def plot_partition(C, ell, candidates, eps: float, path: str, labels=None,
                   title: str | None = None) -> dict:
    """Write the picture to ``path``; return the vertex lists that were drawn."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.patches import Polygon
    import matplotlib.pyplot as plt

    C = np.asarray(C, float)
    N = C.shape[0]
    labels = list(labels or ['q1', 'q2', 'q3'])
    polys = halfspaces(C, ell, eps)
    colours = plt.get_cmap('tab10')
    fig, ax = plt.subplots(figsize=(6.4, 5.8))
    ax.add_patch(Polygon(TRIANGLE, closed=True, fill=False, lw=1.2, ec='black'))
    drawn = {'S': [], 'T': []}
    for i, (H, b) in enumerate(polys):
        col = colours(i % 10)
        T = polygon(H[:N], b[:N])                        # dominance region T_i: first N rows
        S = polygon(H, b)                                # S_i: all N + 1 rows
        drawn['T'].append(T.tolist())
        drawn['S'].append(S.tolist())
        for verts, alpha, ls in ((T, 0.15, ':'), (S, 0.6, '--')):
            if len(verts) >= 3:
                ax.add_patch(Polygon(to_triangle(verts), closed=True, fc=col, alpha=alpha,
                                     ec='black', ls=ls, lw=0.8))
            elif len(verts):
                xy = to_triangle(verts)
                ax.plot(xy[:, 0], xy[:, 1], color=col, lw=2.5, alpha=alpha + 0.3)
        xy = to_triangle(np.asarray(candidates, float)[i])
        ax.plot(*xy, 'o', ms=8, mfc=col, mec='black',
                label=f'p_{i + 1} (ρ_{i + 1}): S_{i + 1} dark, T_{i + 1} light')
    for k, name in enumerate(labels):
        off = TRIANGLE[k] - TRIANGLE.mean(axis=0)
        ax.annotate(name, TRIANGLE[k] + 0.06 * off / np.linalg.norm(off), ha='center',
                    va='center', fontsize=11)
    ax.set_title(title or f'partition of P for ε = {eps:.3g}')
    ax.set_aspect('equal')
    ax.set_xlim(-0.12, 1.12)
    ax.set_ylim(-0.12, 1.0)
    ax.axis('off')
    ax.legend(loc='upper right', fontsize=8, framealpha=0.9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return drawn
