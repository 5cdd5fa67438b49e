"""Paths in params files are resolved one way and checked with one line naming the
parameter, exit 2 (issue 19, item 6): ``~`` expanded, relative to the current directory,
'' the packaged default; a missing file, a directory, an output under a file are refused
by switcher_node, sim_node and recorder_node before they use them."""
import os
import subprocess
import sys

import pytest

from rsr_ros.errors import BundleError, ConfigError
from rsr_ros.nodes import param_paths

#: Seconds a node process may take to refuse its parameters.
NODE_TIMEOUT_S = 60
#: pybullet's import banner, printed by its C library on stderr (not the node's line).
PYBULLET_BANNER = 'pybullet build time'


def test_resolution_expands_home_and_is_relative_to_the_current_directory(tmp_path,
                                                                          monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert param_paths.resolve('') == ''
    assert param_paths.resolve('cfg/a.yaml') == str(tmp_path / 'cfg' / 'a.yaml')
    assert param_paths.resolve('~/a.yaml') == os.path.join(os.path.expanduser('~'), 'a.yaml')
    assert param_paths.resolve('/x/../y.json') == '/y.json'
    (tmp_path / 'a.yaml').write_text('x: 1\n')
    assert param_paths.input_file('config', 'a.yaml') == str(tmp_path / 'a.yaml')
    assert param_paths.input_file('config', '') == ''


def test_an_input_file_must_exist_be_a_file_and_readable(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=r"parameter 'config': 'no\.yaml' \(/.*/no\.yaml\): "
                                          r'no such file'):
        param_paths.input_file('config', 'no.yaml')
    with pytest.raises(BundleError, match="parameter 'bundle': .*: is a directory, not a file"):
        param_paths.input_file('bundle', str(tmp_path), BundleError)
    os.mkfifo(tmp_path / 'fifo')
    with pytest.raises(ConfigError, match='is not a regular file'):
        param_paths.input_file('config', 'fifo')
    secret = tmp_path / 'secret.yaml'
    secret.write_text('x: 1\n')
    secret.chmod(0)
    if os.access(secret, os.R_OK):          # root reads anything
        assert param_paths.input_file('config', str(secret)) == str(secret)
    else:
        with pytest.raises(ConfigError, match='not readable'):
            param_paths.input_file('config', str(secret))


def test_an_output_needs_a_directory_it_can_create_it_in(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert param_paths.output_path('output', 'runs/new/run.mcap') == \
        str(tmp_path / 'runs' / 'new' / 'run.mcap')
    assert param_paths.output_path('output', 'bag/') == str(tmp_path / 'bag') + os.sep
    (tmp_path / 'afile').write_text('x')
    with pytest.raises(ConfigError, match=f"parameter 'output': .*: {tmp_path / 'afile'} is "
                                          f'not a directory'):
        param_paths.output_path('output', 'afile/run.mcap')
    assert param_paths.output_path('output', '') == ''


def run_node(node: str, params_yaml: str, tmp_path, cwd=None) -> subprocess.CompletedProcess:
    """Run ``node`` with a params file holding ``params_yaml``; its stderr without the
    pybullet banner."""
    path = tmp_path / 'params.yaml'
    path.write_text(params_yaml)
    run = subprocess.run([sys.executable, '-m', f'rsr_ros.nodes.{node}', '--ros-args',
                          '--params-file', str(path)], capture_output=True, text=True,
                         timeout=NODE_TIMEOUT_S, cwd=cwd or tmp_path)
    assert 'Traceback' not in run.stderr + run.stdout, run.stderr
    run.stderr = ''.join(line for line in run.stderr.splitlines(keepends=True)
                         if not line.startswith(PYBULLET_BANNER))
    return run


@pytest.mark.parametrize('node, params, needle', [
    ('switcher_node', 'bundle: ~/no/such/bundle.json',
     "switcher_node: error: parameter 'bundle': '~/no/such/bundle.json' ({home}/no/such/"
     'bundle.json): no such bundle (run `rsr synth` first)'),
    ('switcher_node', 'config: cfg',
     "switcher_node: error: parameter 'config': 'cfg' ({tmp}/cfg): is a directory, not a file"),
    ('sim_node', 'config: missing.yaml',
     "sim_node: error: parameter 'config': 'missing.yaml' ({tmp}/missing.yaml): no such file"),
    ('recorder_node', 'output: afile/run.mcap',
     "recorder_node: error: parameter 'output': 'afile/run.mcap' ({tmp}/afile/run.mcap): "
     '{tmp}/afile is not a directory'),
])
def test_a_bad_path_in_a_params_file_is_one_line_exit_2(tmp_path, node, params, needle):
    (tmp_path / 'cfg').mkdir()
    (tmp_path / 'afile').write_text('x')
    name = 'recorder' if node == 'recorder_node' else node
    run = run_node(node, f'{name}:\n  ros__parameters:\n    {params}\n', tmp_path)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert lines == [needle.format(home=os.path.expanduser('~'), tmp=tmp_path)], lines
