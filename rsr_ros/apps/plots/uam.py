"""Fig. 4 of paper §V-B: the UAM experiment's delay curves and its estimate of p.

Drawn by ``rsr_ros.apps.experiments.uam.run`` from its simulated policies.
"""
from __future__ import annotations

import numpy as np

#: Colour and line style per policy.
STYLE = {'switching': ('tab:purple', '-'), 'library': ('tab:orange', '-'),
         're-synthesis': ('black', '--'), 'uninformed': ('tab:gray', '-')}


def plot(path: str, data: dict, runs: int) -> None:
    """Fig. 4: weighted maximum delay per policy (top), true and estimated p (bottom).

    ``data``: ``P`` the true p per minute, ``curves`` {policy: delay per minute},
    ``estimate`` the mean estimate per minute, ``switches`` run 1's (run, minute, from, to)
    under switching, ``adoptions`` the minutes the library policy's run 1 adopted a strategy.
    """
    import matplotlib  # heavy: loaded only when a figure is drawn
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    P, estimate = data['P'], data['estimate']
    t = np.arange(len(P))
    fig, (top, bot) = plt.subplots(2, 1, figsize=(8, 6), sharex=True,
                                   gridspec_kw={'height_ratios': [3, 2]})
    for name, y in data['curves'].items():
        top.plot(t, y, color=STYLE[name][0], ls=STYLE[name][1], lw=1.6, label=name)
    for k, (_r, ts, _i, _j) in enumerate(data['switches']):
        top.axvline(ts, color='k', lw=0.6, alpha=0.8,
                    label='switch (run 1)' if k == 0 else None)
    for k, ts in enumerate(data.get('adoptions', ())):
        top.axvline(ts, color='tab:orange', lw=1.0, ls=':',
                    label='library adopts (run 1)' if k == 0 else None)
    top.set_ylabel('max$_i$ q$_i$·delay$_i$ (min)')
    top.set_title(f'UAM hub: average maximum delay over {runs} runs '
                  f'(no Theorem-1 bounds: cost not linear in p)', fontsize=10)
    top.legend(loc='upper left', fontsize=8)
    colors = ('red', 'gold', 'blue', 'green')
    for j, (name, c) in enumerate(zip(('A', 'B', 'C', 'none'), colors)):
        bot.plot(t, P[:, j], color=c, lw=1.8, label=f'q$_{{{name}}}$')
        bot.plot(t, estimate[:, j], color=c, lw=0.9, ls=':')
    bot.set_ylabel('probability (dotted: mean estimate)')
    bot.set_xlabel('time (min)')
    bot.set_ylim(0, 1)
    bot.legend(loc='upper right', ncol=4, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
