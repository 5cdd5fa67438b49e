"""Lint the ROS way: ament_flake8 and ament_pep257 over the package and its tests."""
from conftest import REPO
import pytest

PATHS = [str(REPO / 'rsr_ros'), str(REPO / 'test'), str(REPO / 'tools'), str(REPO / 'setup.py')]
#: Docstring wording rules we relax (see test/flake8.ini); structure rules stay on.
PEP257_IGNORES = ['D205', 'D209', 'D213', 'D400', 'D401', 'D402', 'D415']


@pytest.mark.linter
def test_flake8():
    from ament_flake8.main import main_with_errors
    rc, errors = main_with_errors(argv=['--config', str(REPO / 'test' / 'flake8.ini'), *PATHS])
    assert rc == 0, f'{len(errors)} flake8 errors:\n' + '\n'.join(errors[:40])


@pytest.mark.linter
def test_pep257():
    from ament_pep257.main import main
    rc = main(argv=['--add-ignore', *PEP257_IGNORES, '--', *PATHS])
    assert rc == 0, 'pep257 errors: see the output above'
