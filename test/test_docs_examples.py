"""Every fenced ```python block in README.md and docs/*.md runs as written (issue 16).

A block runs as a script in a fresh interpreter, as a reader pasting it would run it, from a
scratch folder whose strategies/, specs/ and config/ are the repository's: relative paths
read as from the repository root, and what an example writes lands in the scratch folder.
Every fence names its language, so that no Python block escapes as an unlabelled one.
"""
import os
import re
import subprocess
import sys

from conftest import REPO
import pytest

#: The documents whose examples must run.
DOCS = [REPO / 'README.md', *sorted((REPO / 'docs').glob('*.md'))]
#: An opening or closing fence at the start of a line, with its language (empty: none).
FENCE = re.compile(r'^```(\S*)[ \t]*$', re.M)
#: Fence languages: python blocks run; the others are shell commands, data or output.
LANGUAGES = {'python', 'bash', 'json', 'text'}
#: Folders of the repository the examples read by relative path.
DATA = ('strategies', 'specs', 'config')
#: Seconds one example may take (the slowest, docs/sim.md's, takes about 3 s idle).
EXAMPLE_TIMEOUT_S = 120


def fenced_blocks() -> list[tuple[str, int, str, str]]:
    """(document, line of the opening fence, language, code) of every fenced block."""
    out = []
    for doc in DOCS:
        text = doc.read_text(encoding='utf-8')
        fences = list(FENCE.finditer(text))
        assert len(fences) % 2 == 0, f'{doc.relative_to(REPO)}: a fence is not closed'
        for start, end in zip(fences[::2], fences[1::2]):
            assert end.group(1) == '', \
                f'{doc.relative_to(REPO)}: fences out of step near line {line_of(text, end)}'
            out.append((str(doc.relative_to(REPO)), line_of(text, start), start.group(1),
                        text[start.end() + 1:end.start()]))
    return out


def line_of(text: str, match) -> int:
    return text.count('\n', 0, match.start()) + 1


EXAMPLES = [pytest.param(code, id=f'{doc}:{line}')
            for doc, line, language, code in fenced_blocks() if language == 'python']


def test_every_fence_names_its_language():
    bad = [f'{doc}:{line}: {language or "(none)"}'
           for doc, line, language, _ in fenced_blocks() if language not in LANGUAGES]
    assert not bad, f'fence languages must be one of {sorted(LANGUAGES)}: {bad}'
    assert len(EXAMPLES) >= 6       # README, belief, logs, sim, specs, switching


@pytest.mark.parametrize('code', EXAMPLES)
def test_example_runs(code, tmp_path):
    for name in DATA:
        (tmp_path / name).symlink_to(REPO / name)
    env = dict(os.environ)           # this checkout's rsr_ros, however it is installed
    env['PYTHONPATH'] = os.pathsep.join([str(REPO), env.get('PYTHONPATH', '')]).rstrip(
        os.pathsep)
    out = subprocess.run([sys.executable, '-c', code], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=EXAMPLE_TIMEOUT_S)
    assert out.returncode == 0, out.stderr[-3000:]
    assert 'Traceback' not in out.stderr, out.stderr[-3000:]
