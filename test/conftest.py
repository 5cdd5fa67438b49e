"""Test-wide settings: ROS discovery stays on this host; each test process has its own domain."""
import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# Distinct per test process (pytest-xdist workers, parallel CI jobs); 1..100 are valid ids.
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ.setdefault('MPLBACKEND', 'Agg')

from pathlib import Path  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402

import pytest  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
#: Files and folders of the source tree that make up the ROS package.
PACKAGE_PARTS = ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'rsr_ros', 'config',
                 'strategies', 'launch')


@pytest.fixture(scope='session')
def colcon_install(tmp_path_factory):
    """Build the package with colcon (symlink install) in a temporary workspace, once.

    Returns the workspace's ``install`` folder: ``install/rsr_ros/lib/rsr_ros/<exe>`` is
    what ``ros2 run rsr_ros <exe>`` executes on a full ROS 2 install.
    """
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'rsr_ros'
    src.mkdir(parents=True)
    for part in PACKAGE_PARTS:
        if (REPO / part).exists():
            (src / part).symlink_to(REPO / part)
    colcon = Path(sys.executable).with_name('colcon')
    proc = subprocess.run(
        [str(colcon), 'build', '--symlink-install', '--event-handlers', 'console_cohesion-'],
        cwd=ws, capture_output=True, text=True, timeout=300,
        env={**os.environ, 'COLCON_HOME': str(ws / '.colcon')})
    if proc.returncode != 0:
        pytest.fail(f'colcon build failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}')
    # colcon writes build artefacts (egg-info) next to the sources; keep the repo clean
    shutil.rmtree(REPO / 'rsr_ros.egg-info', ignore_errors=True)
    return ws / 'install'


def install_env(install: Path) -> dict:
    """Environment in which the colcon install's executables run (as `ros2 run` does)."""
    site = next((install / 'rsr_ros' / 'lib').glob('python3*/site-packages'))
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(site), env.get('PYTHONPATH', '')]).rstrip(os.pathsep)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [str(install / 'rsr_ros'), env.get('AMENT_PREFIX_PATH', '')]).rstrip(os.pathsep)
    return env


class RosHarness:
    """One private rclpy context with an executor, for in-process node tests.

    ``add`` puts a node on the executor (and destroys it at ``close``); ``spin_until``
    spins until a condition holds, failing after ``wait_s`` (discovery can take seconds).
    """

    def __init__(self, wait_s: float = 15.0):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.wait_s = wait_s
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, condition, what: str) -> None:
        import time
        deadline = time.monotonic() + self.wait_s
        while not condition():
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            self.executor.spin_once(timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        import time
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        import rclpy
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


def read_until(proc, text: str, timeout: float) -> str:
    """Read a child process's stdout (bytes pipe) until ``text`` appears; fail on timeout."""
    import select
    import time
    deadline, seen = time.monotonic() + timeout, ''
    while text not in seen:
        left = deadline - time.monotonic()
        assert left > 0 and proc.poll() is None, f'no {text!r} from the process: {seen!r}'
        if select.select([proc.stdout], [], [], left)[0]:
            seen += os.read(proc.stdout.fileno(), 4096).decode(errors='replace')
    return seen
