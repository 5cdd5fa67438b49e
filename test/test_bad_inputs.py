"""Every bad input is one line on stderr and exit 2, never a traceback (issue 11, item 11).

One test per case of the issue; the log-file cases (truncated, random, length bombs, a
/decision record nested 100 000 deep) are also in test_log_fuzz.py, and the recorder's
``flush_period: .nan`` in test_recorder.py.
"""
import json
import os
import shutil
import subprocess
import sys

from conftest import REPO, write_config
import pytest
from rclpy import serialization
from std_msgs.msg import String

from rsr_ros.apps.cli import main as rsr
from rsr_ros.bundle import format as bundles
from rsr_ros.logs.writer import McapWriter
from rsr_ros.nodes import belief_node
from rsr_ros.nodes.spin import check_params_file

BUNDLE = REPO / 'strategies' / 'service_robot' / 'bundle.json'
NODES = ('belief_node', 'sim_node', 'switcher_node', 'recorder_node')
NODE_TIMEOUT_S = 60
PYBULLET_BANNER = 'pybullet build time'


def one_line_exit_2(capsys, argv, needle: str) -> None:
    """``rsr argv`` exits 2 with exactly one stderr line containing ``needle``."""
    assert rsr(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err


def node_run(node: str, *ros_args):
    """Run a node; its stderr without pybullet's import banner (printed by the C library)."""
    run = subprocess.run([sys.executable, '-m', f'rsr_ros.nodes.{node}', '--ros-args',
                          *ros_args], capture_output=True, text=True, timeout=NODE_TIMEOUT_S)
    assert 'Traceback' not in run.stderr + run.stdout, run.stderr
    run.stderr = ''.join(line for line in run.stderr.splitlines(keepends=True)
                         if not line.startswith(PYBULLET_BANNER))
    return run


def edited_bundle(tmp_path, change) -> str:
    data = json.loads(BUNDLE.read_text())
    change(data)
    path = tmp_path / 'bundle.json'
    path.write_text(json.dumps(data))
    return str(path)


def test_directory_as_bundle(tmp_path, capsys):
    one_line_exit_2(capsys, ['table', '--no-exact', '--bundle', str(tmp_path)],
                    'is a directory')
    with pytest.raises(bundles.BundleError, match='is a directory'):
        bundles.load(str(tmp_path))


def test_directory_as_config(tmp_path, capsys):
    one_line_exit_2(capsys, ['synth', '--config', str(tmp_path), '--out',
                             str(tmp_path / 'b.json')], 'is a directory')


def test_nan_capacity_in_config(tmp_path, capsys):
    config = write_config(tmp_path, capacity=float('nan'))
    assert 'capacity: .nan' in open(config, encoding='utf-8').read()
    one_line_exit_2(capsys, ['synth', '--config', config, '--out', str(tmp_path / 'b.json')],
                    'battery.capacity must be a finite number')


def test_binary_config_file(tmp_path, capsys):
    config = tmp_path / 'cfg.yaml'
    config.write_bytes(bytes(range(256)) * 4)
    one_line_exit_2(capsys, ['synth', '--config', str(config), '--out',
                             str(tmp_path / 'b.json')], str(config))


def test_partition_out_in_a_missing_folder(tmp_path, capsys):
    out = tmp_path / 'no' / 'such' / 'dir' / 'p.png'
    one_line_exit_2(capsys, ['partition', '--out', str(out)], 'no such directory')
    assert not (tmp_path / 'no').exists()


def test_synth_out_under_a_file(tmp_path, capsys):
    afile = tmp_path / 'a_file'
    afile.write_text('x')
    one_line_exit_2(capsys, ['synth', '--out', str(afile / 'x.json')], 'is a file')


@pytest.mark.parametrize('node', NODES)
def test_missing_params_file(node, tmp_path):
    run = node_run(node, '--params-file', str(tmp_path / 'missing.yaml'))
    assert run.returncode == 2, run.stderr
    assert run.stderr.strip().splitlines() == [
        f'{node}: error: --params-file {tmp_path / "missing.yaml"}: No such file or directory']


@pytest.mark.parametrize('text, needle', [
    (b'belief:\n  ros__parameters:\n    rooms: [R1\n', 'not valid YAML at line'),
    (bytes(range(256)), 'not a UTF-8 text file'),
    (b'- just\n- a list\n', 'expected node names mapping to ros__parameters'),
    (b'belief:\n  rooms: [R1]\n', 'expected node names mapping to ros__parameters')])
def test_malformed_params_file(tmp_path, text, needle):
    path = tmp_path / 'params.yaml'
    path.write_bytes(text)
    with pytest.raises(Exception, match=needle):
        check_params_file(str(path))
    run = node_run('belief_node', '--params-file', str(path))
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert needle in run.stderr


def test_player_params_file_is_checked_too(tmp_path):
    path = tmp_path / 'run.mcap'
    with McapWriter(str(path)) as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String')
        writer.write('/chatter', serialization.serialize_message(String(data='x')), 1)
    run = subprocess.run([sys.executable, '-m', 'rsr_ros.nodes.player_node', str(path),
                          '--ros-args', '--params-file', str(tmp_path / 'missing.yaml')],
                         capture_output=True, text=True, timeout=NODE_TIMEOUT_S)
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1, run.stderr


def test_belief_publish_rate_1e_300():
    values = {name: default for name, (default, _) in belief_node.PARAMETERS.items()}
    with pytest.raises(Exception, match='publish_rate'):
        belief_node.check_parameters({**values, 'publish_rate': 1e-300})
    belief_node.check_parameters({**values, 'publish_rate': 0.0})      # off is fine
    run = node_run('belief_node', '-p', 'publish_rate:=1e-300')
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert 'publish_rate' in run.stderr


def test_decision_record_nested_100000_deep(tmp_path, capsys):
    path = tmp_path / 'run.mcap'
    with McapWriter(str(path)) as writer:
        writer.add_topic('/decision', 'std_msgs/msg/String')
        writer.write('/decision', serialization.serialize_message(
            String(data='[' * 100_000 + ']' * 100_000)), 1)
    one_line_exit_2(capsys, ['replay', '--no-plot', str(path)], 'nested deeper than')


@pytest.mark.parametrize('value', ['Infinity', '-Infinity', 'NaN'])
def test_infinite_epsilon_in_a_bundle(tmp_path, capsys, value):
    path = edited_bundle(tmp_path, lambda d: d.update(epsilon='EPS'))
    text = open(path, encoding='utf-8').read().replace('"EPS"', value)
    open(path, 'w', encoding='utf-8').write(text)
    one_line_exit_2(capsys, ['table', '--no-exact', '--bundle', path],
                    'epsilon: must be a finite non-negative number')


@pytest.mark.parametrize('command', ['table', 'cover'])
def test_stale_fingerprint_with_no_exact(tmp_path, capsys, command):
    path = edited_bundle(tmp_path, lambda d: d['game'].update(fingerprint='0' * 64))
    one_line_exit_2(capsys, [command, '--no-exact', '--bundle', path], 'stale bundle')
    config = write_config(tmp_path, capacity=100.0)   # same game, another config file text
    shutil.copy(BUNDLE, tmp_path / 'current.json')
    assert os.path.exists(config)
    assert rsr([command, '--no-exact', '--bundle', str(tmp_path / 'current.json')]) == 0


@pytest.mark.parametrize('run_id', ['../x', '..', 'a/b', '/tmp/x', ''])
def test_demo_run_id_outside_the_runs_dir(tmp_path, capsys, run_id):
    with pytest.raises(SystemExit) as exit_info:
        rsr(['demo', '--runs-dir', str(tmp_path / 'runs'), '--run-id', run_id])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and '--run-id' in err, err
    assert not (tmp_path / 'runs').exists() and not (tmp_path / 'x').exists()
