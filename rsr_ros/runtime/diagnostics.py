"""What the mission runtime reports: its counters and one status per concern of the robot
contract (docs/robot_contract.md §5), which switcher_node publishes on ``/diagnostics``."""
from __future__ import annotations


def counts(rt) -> dict:
    """Breaches, re-anchors, recovery switches, alarms, recoveries, rejected readings."""
    c = dict(rt._monitor.counts)
    c['rejected_readings'] = rt.gate.rejected
    return c


def statuses(rt) -> list[tuple[str, str, str]]:
    """(name, 'OK' | 'WARN' | 'ERROR', why) for the battery input, the abstraction monitor,
    safety (ERROR while the alarm holds), the wait (WARN when overdue) and, when enabled, the
    strategy library."""
    safety = ('ERROR', f'SAFETY ALARM: {rt.alarm}; recovery: {rt.waiting}') \
        if rt.alarm else ('OK', f'ρ{rt.active + 1} at {rt._state_text()}')
    w = rt.wait
    wait = ('WARN' if w.overdue(rt.now) else 'OK',
            f'{w.text} for {rt.now - w.since:.1f} s (game: {w.expected:.1f} s)')
    out = [('battery input', *rt.gate.status(rt.now)),
           ('abstraction', *rt._monitor.status()), ('safety', *safety), ('wait', *wait)]
    if rt.library is not None:
        out.append(('strategy library', *library_status(rt.library)))
    return out


def library_status(lib) -> tuple[str, str]:
    """The strategy library's size, pending requests, last adoption; WARN while it holds the
    runtime's inputs or when its latest outcome was a failure."""
    s = lib.status()
    text = (f'{s["size"]}/{s["cap"]} strategies ({s["mode"]}); pending: '
            f'{len(s["pending"])}; last adoption: {s["last_adoption"] or "none"}')
    if s['holding']:
        return 'WARN', f'holding inputs for a due strategy; {text}'
    if s['last_failure']:
        return 'WARN', f'{text}; last outcome: {s["last_failure"]}'
    return 'OK', text


def wait_status(rt) -> dict:
    """What the runtime waits for now (the forecast wait), JSON-able."""
    w = rt.wait
    return {'waiting': w.text, 'wait_kind': w.kind, 'wait_target': w.target,
            'waiting_s': rt.now - w.since, 'expected_s': w.expected,
            'overdue': w.overdue(rt.now), 'goal': rt.goal.name,
            'state': rt.game.state_name(rt.g)}
