"""The README's Python API example runs as written, and the API names it promises exist."""
import os
import re
import subprocess
import sys

import rsr_ros

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def readme_example() -> str:
    text = open(os.path.join(ROOT, 'README.md'), encoding='utf-8').read()
    section = text[text.index('## Python API'):]
    return re.search(r'```python\n(.*?)```', section, re.S).group(1)


def test_readme_api_example_runs():
    code = readme_example()
    assert len(code.strip().splitlines()) <= 15
    out = subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    first, second = out.stdout.strip().splitlines()
    assert first.split()[0] in rsr_ros.domains.get('service_robot').game.output_names
    assert second.split()[0] in ('R1', 'R4', 'R8', 'dock')


def test_public_names():
    for name in ('load_bundle', 'SwitchedController', 'MissionRuntime', 'Switcher'):
        assert hasattr(rsr_ros, name), name
    assert rsr_ros.domains.get('uam').name == 'uam'


def test_switcher_node_runs_an_injected_runtime():
    """A runtime built by the caller is the one the node runs (no files read)."""
    from conftest import RosHarness
    from rclpy.parameter import Parameter

    from rsr_ros.nodes.switcher_node import SwitcherNode
    domain = rsr_ros.domains.get('service_robot')
    runtime = rsr_ros.MissionRuntime(rsr_ros.load_bundle(rsr_ros.bundle.format.default_path(
        'service_robot')), domain)
    ros = RosHarness()
    try:
        node = ros.add(SwitcherNode(runtime=runtime, context=ros.context, parameter_overrides=[
            Parameter('bundle', value='/no/such/bundle.json'),
            Parameter('belief_timeout', value=3.5)]))
        assert node.runtime is runtime
        assert runtime.belief_timeout == 3.5       # the node's parameters still apply
    finally:
        ros.close()
