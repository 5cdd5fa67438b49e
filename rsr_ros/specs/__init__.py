"""GR(1) spec formats of the slugs toolchain: slugsin and structured slugs (see docs/specs.md).

Both parsers return the symbolic IR ``rsr_ros.core.symbolic.spec.SymbolicSpec`` and raise
``SpecError`` naming ``source:line:col`` of the offending input.
"""
from __future__ import annotations

from rsr_ros.errors import UsageError


class SpecError(UsageError):
    """A malformed spec (exit 2): the message is ``source:line:col: what is wrong``."""

    def __init__(self, message: str, source: str = '', line: int | None = None,
                 col: int | None = None):
        self.reason = message
        self.source = source or '<string>'
        self.line = line
        self.col = col
        where = self.source
        if line is not None:
            where += f':{line}'
            if col is not None:
                where += f':{col}'
        super().__init__(f'{where}: {message}')


def read_spec(path) -> str:
    """The text of a spec file; SpecError (one line) when it cannot be read as text."""
    try:
        with open(path, encoding='utf-8') as f:
            return f.read()
    except OSError as e:
        raise SpecError(f'cannot read spec: {e.strerror}', str(path)) from None
    except UnicodeDecodeError:
        raise SpecError('cannot read spec: not a text file (invalid UTF-8)', str(path)) from None
