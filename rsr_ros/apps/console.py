"""Shared terminal output (rich): the console and the bundle summary."""
from __future__ import annotations

from rich.console import Console
from rich.table import Table

console = Console(highlight=False)


def fmt_vec(v, digits: int = 2) -> str:
    return '[' + ', '.join(f'{float(x):.{digits}f}' for x in v) + ']'


def print_bundle_summary(b) -> None:
    """Strategies, winning regions, cost matrix, ℓ, candidates, game size, schema version."""
    g = b['game']
    console.print(f'[bold]bundle[/] domain={b["domain"]} schema_version={b["schema_version"]} '
                  f'game: {g["num_states"]} states, {g["num_inputs"]} inputs, '
                  f'{g["num_outputs"]} outputs, m={g.get("m")}, n={g.get("n")} '
                  f'fingerprint={str(g.get("fingerprint", ""))[:12]}')
    if g.get('spec'):
        console.print(f'spec: {g["spec"]}')
    labels = b['labels']
    linear = b.get('assumption2', True)
    t = Table(title='strategies' + ('' if linear else ' (cost of strategy i at candidate j)'))
    t.add_column('i')
    t.add_column('candidate p_i')
    t.add_column('|W_i|', justify='right')
    cols = labels if linear else [f'p_{j + 1}' for j in range(len(b['costs'][0]))]
    for name in cols:
        t.add_column(f'C(ρ_i, {"e_" + name if linear else name})', justify='right')
    t.add_column('behaviour')
    for i, s in enumerate(b['strategies']):
        t.add_row(str(i + 1), fmt_vec(b['candidates'][i]), str(len(s['winning'])),
                  *[f'{c:.2f}' for c in b['costs'][i]], s.get('describe', ''))
    console.print(t)
    if linear:
        console.print(f'ℓ = C*(e_j) = {fmt_vec(b["vertex_optimum"])} for {labels}')
        if 'epsilon' in b:
            prop1 = b.get('proposition1_epsilon', b['epsilon'])
            console.print(f'ε = {b["epsilon"]:.4g} ({b.get("epsilon_source", "")}; '
                          f'Proposition 1 minimum {prop1:.4g})')
    else:
        console.print('Assumption 2 does not hold for this cost: no Theorem-1 bounds.')
