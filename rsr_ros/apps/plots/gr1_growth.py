"""Growth curve of the GR(1) backends: solve seconds against boolean variables, per family."""
from __future__ import annotations

import os

import matplotlib
import matplotlib.pyplot as plt

matplotlib.use('Agg')

#: One colour per backend, one marker per family.
COLORS = {'explicit': 'tab:red', 'symbolic': 'tab:blue', 'omega': 'tab:green'}
MARKERS = ('o', 's', '^', 'D', 'v')


def plot_growth(rows: list, backends, path: str) -> str:
    """Log-scale solve time (solved specs only) vs variables; timeouts as open markers."""
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    families = list(dict.fromkeys(r['family'] for r in rows))
    for f_idx, family in enumerate(families):
        mine = [r for r in rows if r['family'] == family]
        for backend in backends:
            pts = [(r['variables'], r['backends'][backend]['solve_s']) for r in mine
                   if r['backends'][backend]['status'] == 'ok']
            if not pts:
                continue
            xs, ys = zip(*pts)
            ax.plot(xs, [max(y, 1e-4) for y in ys], marker=MARKERS[f_idx % len(MARKERS)],
                    color=COLORS.get(backend), label=f'{backend} · {family}', lw=1.2, ms=5)
            out = [(r['variables'], r['backends'][backend]['timeout_s']) for r in mine
                   if r['backends'][backend]['status'] == 'timeout']
            if out:
                ax.scatter(*zip(*out), marker=MARKERS[f_idx % len(MARKERS)],
                           facecolors='none', edgecolors=COLORS.get(backend), s=60)
    ax.set_yscale('log')
    ax.set_xlabel('boolean variables (after bit-blasting)')
    ax.set_ylabel('solve time [s] (open marker: timeout)')
    ax.set_title('GR(1) backends on the spec families')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=7, ncol=3, loc='upper left')
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
