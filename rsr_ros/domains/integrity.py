"""Bundle integrity: a loaded bundle is re-checked against the domain it is used with.

The JSON schema check (``rsr_ros.bundle.format.validate``) cannot see a flipped action: the
table is still well formed.  Before a bundle drives a robot, every strategy is re-checked
by the independent fair-SCC checker (``rsr_ros.core.check``, not the fixpoint that made
it) from every state of its claimed winning region W_i, and the recovery strategy likewise;
this takes milliseconds (see docs/robot_contract.md).  ``rsr synth --if-stale`` rebuilds a
bundle that fails; switcher_node refuses to start on one (exit 2, one line).
"""
from __future__ import annotations

from rsr_ros.core.check import check_strategy
from rsr_ros.domains.recovery import load_recovery
from rsr_ros.errors import BundleError

#: Domains whose runtime plays the bundle's recovery strategy on a safety alarm: a bundle
#: of theirs without one is stale (``rsr synth --if-stale`` adds it; the runtime runs it,
#: but a safety alarm then holds the robot where it is).
RECOVERY_DOMAINS = ('service_robot', 'service_robot_robust')


def check_bundle(domain, bundle) -> None:
    """Raise BundleError naming the first strategy the checker refutes (or another game)."""
    have, want = bundle['game'].get('fingerprint'), domain.fingerprint()
    if have != want:
        raise BundleError(f'bundle game.fingerprint {str(have)[:12]} does not match the '
                          f'domain game {want[:12]} (re-run `rsr synth`)')
    for i in range(len(bundle['strategies'])):
        result = check_strategy(domain.game, domain.spec, bundle.strategy(i), bundle.winning(i))
        if not result.ok:
            raise BundleError(f'strategies[{i}] (ρ{i + 1}) fails the independent checker on '
                              f'its claimed winning region: {result.message}')
    if 'recovery' in bundle:
        load_recovery(domain, bundle['recovery'])


def missing(domain, bundle) -> str | None:
    """What a checked bundle lacks for its domain's runtime, or None."""
    if domain.name in RECOVERY_DOMAINS and 'recovery' not in bundle:
        return 'it has no recovery strategy'
    return None
