"""launch/rsr_ros.launch.py, checked without launch_ros (not on PyPI): it parses, and every
executable and params file it names exists."""
import ast
import re

from conftest import REPO
import yaml

LAUNCH = REPO / 'launch' / 'rsr_ros.launch.py'


def console_scripts() -> set[str]:
    setup = ast.parse((REPO / 'setup.py').read_text())
    for node in ast.walk(setup):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    return {re.split(r'\s*=', ast.literal_eval(e))[0].strip()
                            for e in value.elts}
    raise AssertionError('setup.py has no console_scripts')


def launched_nodes(tree) -> tuple[str, ...]:
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, 'id', '') == 'NODES'
                                                for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError('the launch file has no NODES tuple')


def test_launch_file_parses_and_defines_generate_launch_description():
    tree = ast.parse(LAUNCH.read_text(), filename=str(LAUNCH))
    names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in names
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, 'id', '') == 'Node']
    assert calls and all({'package', 'executable', 'parameters'}
                         <= {k.arg for k in c.keywords} for c in calls)


def test_every_launched_executable_and_params_file_exists():
    nodes = launched_nodes(ast.parse(LAUNCH.read_text()))
    assert set(nodes) == {'sim_node', 'belief_node', 'switcher_node', 'recorder_node'}
    scripts = console_scripts()
    for name in nodes:
        assert name in scripts, f'{name} is not a console script in setup.py'
        assert (REPO / 'config' / f'{name}.yaml').exists(), f'config/{name}.yaml missing'
        params = yaml.safe_load((REPO / 'config' / f'{name}.yaml').read_text())
        assert len(params) == 1 and 'ros__parameters' in next(iter(params.values())), \
            f'config/{name}.yaml is not a params file for one node'
