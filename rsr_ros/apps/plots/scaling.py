"""Scaling curve of service-robot synthesis: seconds and peak memory against candidate rooms."""
from __future__ import annotations

import matplotlib
import matplotlib.pyplot as plt

matplotlib.use('Agg')

#: Colours and labels per method of ``rsr_ros.apps.benchmarks.scaling``.
STYLE = {'dp': ('tab:blue', 'knowledge DP (service_robot.knowledge_dp)'),
         'explicit': ('tab:red', 'explicit dense game (core.gr1 + core.optimal)')}


def plot(rows: list, path: str) -> str:
    """Two panels: build + solve seconds (log) and peak RSS (MB, log) against c."""
    fig, (ax_t, ax_m) = plt.subplots(1, 2, figsize=(10, 4))
    for method, (color, label) in STYLE.items():
        pts = sorted((r['c'], r['seconds'], r['peak_rss_mb']) for r in rows
                     if r['method'] == method and 'seconds' in r)
        if not pts:
            continue
        cs, ts, ms = zip(*pts)
        ax_t.plot(cs, ts, marker='o', color=color, label=label)
        ax_m.plot(cs, ms, marker='o', color=color, label=label)
    for ax, ylabel in ((ax_t, 'build + solve [s]'), (ax_m, 'peak resident memory [MB]')):
        ax.set_yscale('log')
        ax.set_xlabel('candidate rooms c')
        ax.set_ylabel(ylabel)
        ax.grid(True, which='both', alpha=0.3)
    ax_t.axhline(10.0, color='grey', ls=':', lw=1)
    ax_t.axhline(60.0, color='grey', ls='--', lw=1)
    ax_m.axhline(4096.0, color='grey', ls='--', lw=1)
    ax_t.legend(fontsize=8, loc='upper left')
    fig.suptitle('Exact cost-optimal synthesis for the service robot, uniform p')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
