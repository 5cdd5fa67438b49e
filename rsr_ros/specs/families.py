"""Parametric GR(1) spec families for benchmarks: grid evasion, room patrol, arbiter.

Each family writes spec text in one of the slugs formats for a size n and states its
boolean-variable count (after bit-blasting). They are written here for `rsr bench --gr1`
(docs/specs.md lists sizes and counts); all are realizable.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from rsr_ros.core.symbolic.spec import bit_width, SymbolicSpec
from rsr_ros.specs import slugsin, structured_slugs


def grid_evasion(n: int) -> str:
    """Grid evasion on n×n: the robot visits two corners in turn and is never caught.

    The obstacle (environment) moves every other step (``tick``), one king move or none; it
    catches the robot by stepping onto the robot's cell, so the robot must stay out of its
    reach, never share its cell, and go to (0, 0) and (n-1, n-1) alternately (``heading``,
    flipped on arrival). The obstacle is assumed to leave the half of the grid nearer each
    corner infinitely often. Small grids are lost (the obstacle corners the robot); larger
    ones are won from part of the state space. Variables: 4·bit_width(0, n-1) + 2.
    """
    m = n - 1
    lines = ['# grid evasion, %dx%d grid (rsr_ros.specs.families.grid_evasion)' % (n, n),
             '[INPUT]', f'ox:0...{m}', f'oy:0...{m}', 'tick', '',
             '[OUTPUT]', f'rx:0...{m}', f'ry:0...{m}', 'heading', '',
             '[ENV_INIT]', f'ox = {m}', f'oy = {m}', '! tick', '',
             '[SYS_INIT]', 'rx = 0', 'ry = 0', '! heading', '',
             '[ENV_TRANS]', "tick' <-> ! tick", "! tick -> ox' = ox & oy' = oy"]
    for v in ('ox', 'oy'):
        lines += [f"{v}' <= {v} + 1", f"{v} <= {v}' + 1"]
    lines += ['', '[SYS_TRANS]']
    for v in ('rx', 'ry'):
        lines += [f"{v}' <= {v} + 1", f"{v} <= {v}' + 1"]
    lines += ["rx' != ox' | ry' != oy'", '# the obstacle must not be able to step onto the robot',
              "ox' != rx | oy' != ry",
              f"heading' <-> (heading ^ (! heading & rx = 0 & ry = 0 | heading & rx = {m} & "
              f'ry = {m}))', '',
              '[ENV_LIVENESS]', f'ox + oy >= {m}', f'ox + oy <= {m}', '',
              '[SYS_LIVENESS]', 'heading', '! heading']
    return '\n'.join(lines) + '\n'


def patrol(n: int) -> str:
    """Room patrol: n rooms on a ring, alarms to answer, a battery to recharge at room 0.

    The environment raises alarms anywhere (``alarm<i>``, inputs); an alarm stays on until
    the robot has been in its room. The robot (``room``) moves to a neighbouring room or
    stays; away from room 0 its battery (capacity n) loses one unit a step, at room 0 it is
    full again, and it must not run flat away from the dock. It must answer every alarm
    (GF ¬alarm_i) and be at the dock infinitely often. Variables:
    n + bit_width(0, n-1) + bit_width(0, n).
    """
    m = n - 1
    lines = ['# room patrol, %d rooms (rsr_ros.specs.families.patrol)' % n, '[INPUT]']
    lines += [f'alarm{i}' for i in range(n)]
    lines += ['', '[OUTPUT]', f'room:0...{m}', f'battery:0...{n}', '', '[ENV_INIT]']
    lines += [f'! alarm{i}' for i in range(n)]
    lines += ['', '[SYS_INIT]', 'room = 0', f'battery = {n}', '', '[ENV_TRANS]']
    for i in range(n):
        lines += [f"alarm{i} & room != {i} -> alarm{i}'", f"room = {i} -> ! alarm{i}'"]
    lines += ['', '[SYS_TRANS]',
              f"room' = room | room' = room + 1 | room' + 1 = room | (room = {m} & room' = 0)"
              f" | (room = 0 & room' = {m})",
              f"room' = 0 -> battery' = {n}", "room' != 0 -> battery' + 1 = battery",
              '', '[SYS_LIVENESS]']
    lines += [f'! alarm{i}' for i in range(n)] + ['room = 0']
    return '\n'.join(lines) + '\n'


def arbiter(n: int) -> str:
    """Arbiter: n clients request (inputs r<i>) and the arbiter grants (outputs g<i>), in slugsin.

    A request is held until granted and withdrawn after; grants only go to requests, at most
    one at a time (one memory buffer: running disjunctions o_k = g_0' ∨ … ∨ g_k'), and every
    request is eventually granted (GF r_i → g_i). Mutual exclusion also holds of the current
    grants, so states with two grants are lost. Variables: 2n.
    """
    lines = ['# arbiter, %d clients (rsr_ros.specs.families.arbiter)' % n, '[INPUT]']
    lines += [f'r{i}' for i in range(n)] + ['', '[OUTPUT]'] + [f'g{i}' for i in range(n)]
    lines += ['', '[ENV_INIT]'] + [f'! r{i}' for i in range(n)]
    lines += ['', '[SYS_INIT]'] + [f'! g{i}' for i in range(n)]
    lines += ['', '[ENV_TRANS]']
    for i in range(n):
        lines += [f"| ! & r{i} ! g{i} r{i}'", f"| ! & r{i} g{i} ! r{i}'"]
    lines += ['', '[SYS_TRANS]'] + [f"| ! g{i}' r{i}'" for i in range(n)]
    if n > 1:
        lines += [_at_most_one([f"g{i}'" for i in range(n)]),      # next grants
                  _at_most_one([f'g{i}' for i in range(n)])]       # and the current ones
    lines += ['', '[SYS_LIVENESS]'] + [f'| ! r{i} g{i}' for i in range(n)]
    return '\n'.join(lines) + '\n'


def _at_most_one(bits: list[str]) -> str:
    """Slugsin 'at most one of bits' in one memory buffer of running disjunctions.

    Element 0 is o_0 = b_0; for k >= 1 element 2k-1 is ok_k = ¬(b_k ∧ o_{k-1}) and 2k is
    o_k = b_k ∨ o_{k-1}; the last element is ⋀_k ok_k (linear size, not pairwise).
    """
    parts = [bits[0]]
    for k in range(1, len(bits)):
        parts += [f'! & {bits[k]} ? {2 * k - 2}', f'| {bits[k]} ? {2 * k - 2}']
    oks = [f'? {2 * k - 1}' for k in range(1, len(bits))]
    parts.append(' '.join(['&'] * (len(oks) - 1) + oks))
    return f'$ {len(parts)} ' + ' '.join(parts)


@dataclass(frozen=True)
class Family:
    """A spec family: text generator, its format's parser, variable count and bench sizes."""

    name: str
    text: Callable[[int], str]
    parser: object
    extension: str
    variables: Callable[[int], int]
    sizes: tuple[int, ...]

    def source(self, n: int) -> str:
        """A file name for size n (used in messages and as the spec's name)."""
        return f'{self.name}_{n}{self.extension}'

    def spec(self, n: int) -> SymbolicSpec:
        """The parsed spec of size n."""
        return self.parser.parse(self.text(n), self.source(n))


FAMILIES = {
    'grid_evasion': Family('grid_evasion', grid_evasion, structured_slugs, '.structuredslugs',
                           lambda n: 4 * bit_width(0, n - 1) + 2,
                           (3, 4, 5, 6, 8, 12, 16, 24, 32, 48, 64)),
    'patrol': Family('patrol', patrol, structured_slugs, '.structuredslugs',
                     lambda n: n + bit_width(0, n - 1) + bit_width(0, n),
                     (3, 4, 5, 6, 8, 10, 12, 14, 16)),
    'arbiter': Family('arbiter', arbiter, slugsin, '.slugsin', lambda n: 2 * n,
                      (2, 3, 4, 5, 6, 8, 10, 12, 13)),
}
