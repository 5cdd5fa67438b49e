"""The package builds with colcon and installs what `ros2 run rsr_ros <exe>` runs."""
import os
import subprocess
import xml.etree.ElementTree as ET

from conftest import install_env, REPO

from rsr_ros.logs import msgdefs

EXECUTABLES = ('rsr', 'belief_node', 'switcher_node', 'sim_node', 'recorder_node', 'player_node')


def test_colcon_build_installs_index_marker_and_executables(colcon_install):
    pkg = colcon_install / 'rsr_ros'
    assert (pkg / 'share' / 'ament_index' / 'resource_index' / 'packages' / 'rsr_ros').exists()
    assert (pkg / 'share' / 'rsr_ros' / 'package.xml').exists()
    assert (pkg / 'share' / 'rsr_ros' / 'config' / 'service_robot.yaml').exists()
    for exe in EXECUTABLES:
        path = pkg / 'lib' / 'rsr_ros' / exe
        assert path.exists(), f'{exe} not installed under lib/rsr_ros'
        assert os.access(path, os.X_OK), f'{exe} is not executable'


def test_installed_rsr_runs_from_the_install_space(colcon_install):
    exe = colcon_install / 'rsr_ros' / 'lib' / 'rsr_ros' / 'rsr'
    proc = subprocess.run([str(exe), '--help'], capture_output=True, text=True, timeout=60,
                          env=install_env(colcon_install))
    assert proc.returncode == 0, proc.stderr
    assert 'synth' in proc.stdout


def test_package_xml_is_format_3_and_declares_runtime_dependencies():
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.get('format') == '3'
    deps = {e.text for e in root.findall('exec_depend')}
    for dep in ('rclpy', 'std_msgs', 'geometry_msgs', 'nav_msgs', 'sensor_msgs', 'rosgraph_msgs',
                'python3-numpy', 'python3-scipy', 'python3-yaml'):
        assert dep in deps, dep
    assert root.find('export/build_type').text == 'ament_python'


def test_package_xml_declares_the_message_packages_and_the_template_test_deps():
    root = ET.parse(REPO / 'package.xml').getroot()
    deps = {e.text for e in root.findall('exec_depend')}
    messages = {d for d in deps if d.endswith(('_msgs', '_interfaces'))}
    assert messages == set(msgdefs.MESSAGE_PACKAGES)
    tests = {e.text for e in root.findall('test_depend')}
    # what `ros2 pkg create --build-type ament_python` puts there, and the log tests' reader
    assert {'ament_copyright', 'ament_flake8', 'ament_pep257', 'python3-pytest',
            'python3-rosbags-pip'} <= tests
    # rosdep keys that exist (rosdep/python.yaml): pip keys, not python3-filterpy etc.
    assert {'python3-filterpy-pip', 'python3-pybullet-pip', 'mcap-ros2-support'} <= deps


def test_requirements_are_pinned_and_setuptools_below_80():
    for name in ('requirements-nav2.txt', 'requirements.txt'):
        text = (REPO / name).read_text()
        lines = [ln.split('#')[0].strip() for ln in text.splitlines()]
        reqs = [ln for ln in lines if ln]
        assert reqs and all('==' in r for r in reqs), f'every requirement of {name} is pinned'
    setuptools = next(r for r in reqs if r.startswith('setuptools'))
    assert int(setuptools.split('==')[1].split('.')[0]) < 80
