"""The layering of rsr_ros (docs/CONVENTIONS.md): lower layers never import higher ones,
only the ROS adapters import rclpy, and no import cycle exists at module level.

Every ``import`` statement is parsed, the function-level ones included.
"""
import ast
import os

import pytest

ROOT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'rsr_ros')

#: Layer of each top-level module or package of rsr_ros, lowest first.
LAYERS = {
    'errors': 0, 'version': 0,
    'core': 1,
    'specs': 2, 'bundle': 2,
    'domains': 3,
    'runtime': 4,
    'sim': 5, 'logs': 5,
    'nodes': 6,
    'apps': 7, '__main__': 7, '__init__': 7,    # the package root is the public API
}
#: Distributions that only the ROS adapters may import (rclpy and its middleware).
ROS_ONLY = ('rclpy', 'rosidl_runtime_py', 'rcl_interfaces', 'rosgraph_msgs')


def modules():
    """{dotted module name: path} of every module of the package."""
    out = {}
    for folder, _, files in os.walk(ROOT):
        for name in files:
            if name.endswith('.py'):
                path = os.path.join(folder, name)
                rel = os.path.relpath(path, os.path.dirname(ROOT))[:-3].replace(os.sep, '.')
                out[rel[:-len('.__init__')] if rel.endswith('.__init__') else rel] = path
    return out


MODULES = modules()


def layer(module: str) -> int:
    parts = module.split('.')
    if len(parts) == 1:
        return LAYERS['__init__']
    return LAYERS[parts[1]]


def resolve(name: str) -> str:
    """The deepest rsr_ros module that ``name`` (a module or module.attribute) names."""
    while name not in MODULES and '.' in name:
        name = name.rsplit('.', 1)[0]
    return name


def imports(module: str):
    """(imported name, line, at module level) for every import in ``module``."""
    path = MODULES[module]
    tree = ast.parse(open(path, encoding='utf-8').read(), path)
    top = {id(n) for n in tree.body}
    package = module if path.endswith('__init__.py') else module.rsplit('.', 1)[0]
    for node in ast.walk(tree):
        level = id(node) in top
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno, level
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                anchor = package.split('.')
                anchor = anchor[:len(anchor) - node.level + 1]
                base = '.'.join(anchor + ([base] if base else []))
            for alias in node.names:
                yield f'{base}.{alias.name}', node.lineno, level


def internal_edges(module_level_only=False):
    for module in MODULES:
        for name, line, level in imports(module):
            if name.split('.')[0] == 'rsr_ros' and (level or not module_level_only):
                target = resolve(name)
                if target != module:
                    yield module, target, line


def test_every_module_has_a_layer():
    unknown = sorted({m.split('.')[1] for m in MODULES if '.' in m} - set(LAYERS))
    assert not unknown, f'modules outside the known layers: {unknown} (add them to LAYERS ' \
                        f'and docs/CONVENTIONS.md)'


def test_no_lower_layer_imports_a_higher_one():
    bad = [f'{m} (layer {layer(m)}) imports {t} (layer {layer(t)}) at line {line}'
           for m, t, line in internal_edges() if layer(t) > layer(m)]
    assert not bad, '\n'.join(bad)


def test_only_the_ros_adapters_import_ros():
    bad = [f'{m}:{line} imports {name}' for m in MODULES if not m.startswith('rsr_ros.nodes')
           for name, line, _ in imports(m)
           if name.split('.')[0] in ROS_ONLY or name.split('.')[0].endswith('_msgs')]
    assert not bad, '\n'.join(bad)


def test_no_import_cycle_at_module_level():
    graph = {}
    for m, t, _ in internal_edges(module_level_only=True):
        graph.setdefault(m, set()).add(t)
    state, stack = {}, []

    def visit(m):
        state[m] = 'open'
        stack.append(m)
        for t in sorted(graph.get(m, ())):
            if state.get(t) == 'open':
                cycle = stack[stack.index(t):] + [t]
                pytest.fail('import cycle: ' + ' -> '.join(cycle))
            if t not in state:
                visit(t)
        stack.pop()
        state[m] = 'done'

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_the_checks_catch_a_violation(tmp_path, monkeypatch):
    """The resolver and the layer order see a core module that imports a node."""
    fake = tmp_path / 'bad.py'
    fake.write_text('def f():\n    from rsr_ros.nodes.spin import shutdown\n')
    monkeypatch.setitem(MODULES, 'rsr_ros.core.bad', str(fake))
    edges = [(m, t) for m, t, _ in internal_edges() if m == 'rsr_ros.core.bad']
    assert edges == [('rsr_ros.core.bad', 'rsr_ros.nodes.spin')]
    assert layer('rsr_ros.nodes.spin') > layer('rsr_ros.core.bad')
