"""Pick the spec parser by file extension: ``.slugsin`` or ``.structuredslugs``."""
from __future__ import annotations

import os

from rsr_ros.core.symbolic.spec import SymbolicSpec
from rsr_ros.specs import slugsin, SpecError, structured_slugs

#: File extension -> parser module (each has parse(text, source) and load(path)).
FORMATS = {'.slugsin': slugsin, '.structuredslugs': structured_slugs}


def parser_for(path: str):
    """The parser module for ``path``'s extension (SpecError naming the known ones)."""
    ext = os.path.splitext(str(path))[1].lower()
    if ext not in FORMATS:
        raise SpecError(f'unknown spec format {ext or "(no extension)"!r}: expected one of '
                        + ', '.join(FORMATS), str(path))
    return FORMATS[ext]


def load(path: str) -> SymbolicSpec:
    """Parse a slugsin or structured-slugs file, chosen by its extension."""
    return parser_for(path).load(path)
