"""Subcommands of ``rsr``: one module each, with ``register(subparsers)``."""


def add_domain_args(p, bundle: bool = False) -> None:
    """The arguments that select a domain (and, with ``bundle``, its strategy bundle)."""
    p.add_argument('--domain', default='service_robot', help='service_robot or uam')
    p.add_argument('--config', help='domain config YAML (default: the packaged one)')
    if bundle:
        p.add_argument('--bundle', help='bundle path (default strategies/<domain>/bundle.json)')
