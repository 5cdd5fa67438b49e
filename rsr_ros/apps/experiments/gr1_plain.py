"""The plain symbolic GR(1) fixpoint beside the optimised one (docs/gr1_symbolic.md baseline).

``python -m rsr_ros.apps.experiments.gr1_plain SPEC`` (a .slugsin / .structuredslugs file) or
``... gr1_plain FAMILY N`` prints one JSON line with both solvers' winning-state counts and
their wall and CPU seconds (encoding included). The plain one is slugs' sequence of
operations (synthesisAlgorithm.cpp) on the same encoding, already with the fused Cpre
(``and_exists``/``or_forall``). It has none of the rest: no recycling, no Gauss–Seidel, no
safety start, no early stops.
"""
from __future__ import annotations

import json
import sys
import time

from rsr_ros.core.symbolic import gr1 as gr1_symbolic
from rsr_ros.core.symbolic.encode import and_exists, encode, or_forall
from rsr_ros.specs.families import FAMILIES
from rsr_ros.specs.formats import load


def plain_winning(enc):
    """Z = νZ. ⋀_j μY. ⋁_i νX. cox((F_j ∧ Z') ∨ Y' ∨ (¬E_i ∧ X')), slugs' loop order."""
    bdd = enc.bdd
    not_rho_e, rho_s = ~enc.env_trans, enc.sys_trans
    goals = enc.sys_live or (bdd.true,)
    assumptions = enc.env_live or (bdd.true,)

    def cox(t):
        return or_forall(bdd, not_rho_e, and_exists(bdd, rho_s, t, enc.sys_next),
                         enc.env_next)

    z = bdd.true
    while True:
        z_next = bdd.true
        for f in goals:
            live = f & enc.prime(z)
            y = bdd.false
            while True:
                to_y = live | enc.prime(y)
                y_next = y
                for e in assumptions:
                    x = bdd.true
                    while True:
                        x_next = cox(to_y | (enc.prime(x) & ~e))
                        if x_next == x:
                            break
                        x = x_next
                    y_next |= x
                if y_next == y:
                    break
                y = y_next
            z_next &= y
        if z_next == z:
            return z
        z = z_next


def compare(spec) -> dict:
    """Both solvers on one spec, each with a fresh encoding."""
    out = {'spec': spec.name or spec.source, 'variables': spec.num_bits}
    for name in ('plain', 'symbolic'):
        w0, c0 = time.perf_counter(), time.process_time()
        if name == 'plain':
            enc = encode(spec)
            count = enc.count(plain_winning(enc) & enc.domain)
        else:
            count = gr1_symbolic.solve(spec).num_winning_states
        out[name] = {'winning_states': count, 'wall_s': round(time.perf_counter() - w0, 3),
                     'cpu_s': round(time.process_time() - c0, 3)}
    out['agree'] = out['plain']['winning_states'] == out['symbolic']['winning_states']
    return out


def main(argv: list[str]) -> int:
    spec = FAMILIES[argv[0]].spec(int(argv[1])) if argv[0] in FAMILIES else load(argv[0])
    print(json.dumps(compare(spec)))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
