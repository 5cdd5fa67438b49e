"""Test-wide settings and the helpers several test modules share (import them from here).

ROS discovery stays on this host and each test process has its own domain; the committed
strategy bundles must be byte-identical after the session (tests write temporary copies).
"""
import math
import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# Distinct per test process (pytest-xdist workers, parallel CI jobs); 1..100 are valid ids.
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
if os.environ.get('PYTEST_XDIST_WORKER', '').startswith('gw'):
    # an xdist worker inherits its controller's id: each worker gets the next ones
    os.environ['ROS_DOMAIN_ID'] = str(
        1 + (int(os.environ['ROS_DOMAIN_ID']) + int(os.environ['PYTEST_XDIST_WORKER'][2:]))
        % 100)
os.environ.setdefault('MPLBACKEND', 'Agg')

from pathlib import Path  # noqa: E402
import select  # noqa: E402
import shutil  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
import yaml  # noqa: E402

from rsr_ros import domains  # noqa: E402
from rsr_ros.bundle import format as bundles  # noqa: E402
from rsr_ros.core import polytopes as pt  # noqa: E402
from rsr_ros.core.game import Game, GR1, Strategy  # noqa: E402
from rsr_ros.domains.config import config_dir  # noqa: E402
from rsr_ros.domains.protocol import game_fingerprint, game_summary  # noqa: E402
from rsr_ros.domains.service_robot import ServiceRobot  # noqa: E402
from rsr_ros.nodes.switcher_node import SwitcherNode  # noqa: E402

from ordering import once, pytest_collection_modifyitems  # noqa: E402,F401,I100  (xdist)

REPO = Path(__file__).resolve().parents[1]
#: Files and folders of the source tree that make up the ROS package.
PACKAGE_PARTS = ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'rsr_ros', 'config',
                 'strategies', 'launch')
#: Every node (and the recorder, on SIGTERM too) must exit this soon after SIGINT, seconds.
#: A hang detector, not a timing claim: the nodes stop in well under 2 s on an idle machine
#: (docs/ros.md), but a test on a busy 2-core CI machine must not fail on scheduling delay.
SIGINT_EXIT_SECONDS = 10.0
#: Seconds past SIGINT_EXIT_SECONDS before a process that ignored the signal is killed.
KILL_GRACE_SECONDS = 3.0
#: The committed strategy bundles; no test may change them.
COMMITTED_BUNDLES = sorted((REPO / 'strategies').glob('*/bundle.json'))
#: The parameters of every switcher a test starts, in process or as a process (a test
#: overrides any of them).  The probes publish one belief and keep it (no belief timeout),
#: and they teleport: a probe's first pose is the first goal, not where a robot starts, so
#: the node must not anchor the game state to it (restore_on_start false).
SWITCHER_DEFAULTS = {'belief_timeout': 0.0, 'restore_on_start': False}


@pytest.fixture(scope='session', autouse=True)
def committed_bundles_unchanged():
    """Fail the session when a test wrote to strategies/*/bundle.json (use a tmp copy)."""
    before = {path: path.read_bytes() for path in COMMITTED_BUNDLES}
    yield
    now = sorted((REPO / 'strategies').glob('*/bundle.json'))
    assert now == COMMITTED_BUNDLES, \
        f'bundles appeared or vanished under strategies/ during the tests: {now}'
    changed = [str(path.relative_to(REPO)) for path, data in before.items()
               if path.read_bytes() != data]
    assert not changed, f'the tests changed the committed bundles {changed}'


@pytest.fixture(scope='session')
def colcon_install(tmp_path_factory):
    """Build the package with colcon (symlink install) in a temporary workspace, once.

    Returns the workspace's ``install`` folder: ``install/rsr_ros/lib/rsr_ros/<exe>`` is
    what ``ros2 run rsr_ros <exe>`` executes on a full ROS 2 install.
    """
    return once(tmp_path_factory, 'colcon_install', lambda: _colcon_build(tmp_path_factory))


def _colcon_build(tmp_path_factory) -> Path:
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
    spins until a condition holds, failing after ``wait_s`` (discovery can take seconds);
    ``switcher`` adds a SwitcherNode on ``files`` (config, bundle) with SWITCHER_DEFAULTS.
    """

    def __init__(self, wait_s: float = 15.0, files: tuple[str, str] | None = None):
        self.wait_s = wait_s
        self.config, self.bundle = files if files is not None else (None, None)
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def switcher(self, action_client=None, **params) -> SwitcherNode:
        """A SwitcherNode on this context with switcher_parameters(files, **params)."""
        values = switcher_parameters((self.config, self.bundle), **params)
        return self.add(SwitcherNode(
            context=self.context, action_client=action_client,
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]))

    def spin_until(self, condition, what: str) -> None:
        deadline = time.monotonic() + self.wait_s
        while not condition():
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


def switcher_parameters(files: tuple[str, str], **params) -> dict:
    """The parameters of a test switcher: ``files`` (config, bundle), SWITCHER_DEFAULTS,
    then ``params``."""
    config, bundle = files
    return {'bundle': bundle, 'config': config, **SWITCHER_DEFAULTS, **params}


def switcher_args(files: tuple[str, str], **params) -> list[str]:
    """switcher_parameters as ``--ros-args`` ``-p name:=value`` arguments of a process."""
    args = []
    for name, value in switcher_parameters(files, **params).items():
        text = ('true' if value else 'false') if isinstance(value, bool) else str(value)
        args += ['-p', f'{name}:={text}']
    return args


def read_until(proc, text: str, timeout: float, seen: str = '') -> str:
    """Read a child process's stdout (bytes pipe) until ``text`` appears in ``seen`` and
    what it prints next (returned); fail on timeout."""
    deadline = time.monotonic() + timeout
    while text not in seen:
        left = deadline - time.monotonic()
        assert left > 0 and proc.poll() is None, f'no {text!r} from the process: {seen!r}'
        if select.select([proc.stdout], [], [], left)[0]:
            seen += os.read(proc.stdout.fileno(), 4096).decode(errors='replace')
    return seen


def stop(proc, sig: int = signal.SIGINT, seen: str = '') -> tuple[int, float, str]:
    """Send ``sig`` to ``proc`` and wait for it to exit, killing it after
    SIGINT_EXIT_SECONDS + KILL_GRACE_SECONDS: (exit code, seconds it took, ``seen`` and the
    rest of its piped output)."""
    start = time.monotonic()
    proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=SIGINT_EXIT_SECONDS + KILL_GRACE_SECONDS)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    took = time.monotonic() - start
    if isinstance(out, bytes):
        out = out.decode(errors='replace')
    return proc.returncode, took, seen + (out or '')


def assert_clean_exit(stopped: tuple[int, float, str], what: str = 'the process',
                      log: str | None = None) -> None:
    """Assert what ``stop`` returned: exit 0, within SIGINT_EXIT_SECONDS, no traceback in
    its output (or in ``log``, for a process that writes to a file)."""
    code, took, out = stopped
    out = out if log is None else log
    assert took < SIGINT_EXIT_SECONDS, f'{what} took {took:.2f} s to stop: {out[-3000:]}'
    assert code == 0, f'{what} exited {code}: {out[-3000:]}'
    assert 'Traceback' not in out, f'{what} printed a traceback: {out[-3000:]}'


def assert_stops(proc, sig: int = signal.SIGINT, what: str = 'the process',
                 seen: str = '') -> str:
    """Send ``sig`` to ``proc`` and assert a clean exit (assert_clean_exit); its output."""
    stopped = stop(proc, sig, seen)
    assert_clean_exit(stopped, what)
    return stopped[2]


# -- the service robot on the packaged config ---------------------------------------------
def packaged_config() -> dict:
    """The packaged service_robot.yaml, parsed."""
    with open(os.path.join(config_dir(), 'service_robot.yaml'), encoding='utf-8') as f:
        return yaml.safe_load(f)


def write_config(folder, name='cfg.yaml', **battery) -> str:
    """The packaged config (``battery`` keys overridden) in ``folder``.

    The robot's URDF path is made absolute, so the copy loads from any folder.
    """
    cfg = packaged_config()
    cfg['battery'].update(battery)
    cfg['robot']['urdf'] = os.path.join(config_dir(), cfg['robot']['urdf'])
    path = os.path.join(str(folder), name)
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(cfg, f)
    return path


def write_files(folder) -> tuple[str, str]:
    """(config path, bundle path) in ``folder``: the test config and its synthesized bundle."""
    config = write_config(folder, 'service_robot.yaml')
    path = os.path.join(str(folder), 'bundle.json')
    bundles.save(path, ServiceRobot.from_config(config).build_bundle())
    return config, path


@pytest.fixture(scope='session')
def files(tmp_path_factory):
    """write_files once per session (read-only for the tests: copy before changing)."""
    return write_files(tmp_path_factory.mktemp('service_robot'))


# -- runs several test modules read: each once per run, on whichever xdist worker asks first
# (ordering.once) -------------------------------------------------------------------------------
#: ``rsr demo --only loop``'s seed in the tests: its first round is short (the human is in
#: R4, the first room searched) and the library adopts strategies at its first switching point.
DEMO_LOOP_SEED = 7
#: The in-process comparison the tests share: this seed, two rounds, the true p changing at
#: round 1 (so the oracle synthesizes twice).
POLICY_SEED, POLICY_ROUNDS = 6, 2
POLICY_SCHEDULE = '[{from_round: 0, p: [0.7, 0.1, 0.2]}, {from_round: 1, p: [0.2, 0.1, 0.7]}]'


@pytest.fixture(scope='session')
def demo_loop(tmp_path_factory):
    """``rsr demo --rounds 1 --seed DEMO_LOOP_SEED --only loop`` (four ROS processes, the
    robust game, the strategy library on): (its exit code, its run folder)."""
    from rsr_ros.apps.cli import main as rsr

    def build():
        runs = tmp_path_factory.mktemp('demo_runs')
        code = rsr(['demo', '--rounds', '1', '--seed', str(DEMO_LOOP_SEED), '--only', 'loop',
                    '--runs-dir', str(runs), '--run-id', 'demo'])
        return code, runs / 'demo'
    return once(tmp_path_factory, 'demo_loop', build)


@pytest.fixture(scope='session')
def demo_policies(tmp_path_factory):
    """(the demo's domain, every policy's in-process LoopResult) on POLICY_SEED, POLICY_ROUNDS
    rounds, POLICY_SCHEDULE: ``engine.compare``, one policy after the other."""
    from rsr_ros.apps.loop import engine as eng
    dom = domains.get(eng.DEMO_DOMAIN)
    return dom, once(tmp_path_factory, 'demo_policies', lambda: eng.compare(
        POLICY_SEED, POLICY_ROUNDS, domain=dom, sim_overrides={'schedule': POLICY_SCHEDULE}))


@pytest.fixture(scope='module')
def loaded(files):
    """(bundle, domain) of the test service robot."""
    config, path = files
    return bundles.load(path), ServiceRobot.from_config(config)


@pytest.fixture(scope='module')
def robot(tmp_path_factory):
    """The service-robot domain on the test config."""
    return ServiceRobot.from_config(write_config(tmp_path_factory.mktemp('sr')))


def edge_levels(cfg: dict, d: float) -> int:
    """Independent re-statement of the battery discretisation (percent → levels, ceil)."""
    bat, v = cfg['battery'], cfg['robot']['nav_speed']
    return math.ceil((d * bat['drain_per_metre'] + d / v * bat['drain_per_second'])
                     / bat['resolution'] - 1e-9)


# -- a synthetic strategy set with the real structure (polytopes, cover, commands) -------
def synthetic(n=3, K=12, N=4, seed=0):
    """(R, C, ell, candidates, oracle) for a random finite strategy set.

    R[k] are cost vectors, C*(p) = min_k R[k]·p, and each candidate's strategy is optimal
    at its p_i.
    """
    rng = np.random.default_rng(seed)
    R = rng.uniform(1.0, 20.0, size=(K, n))
    ell = R.min(axis=0)

    def oracle(p):
        return R[int(np.argmin(R @ np.asarray(p)))]

    cand = rng.dirichlet(np.ones(n), size=N)
    C = np.array([oracle(p) for p in cand])
    return R, C, ell, cand, oracle


def optimum(R, p):
    """C*(p) of the synthetic strategy set."""
    return float(np.min(R @ p))


class TableDomain:
    """The synthetic strategy set as a domain whose claims re-derive: one state, one input,
    K outputs; the strategy playing output k costs R[k] (C(ρ, e_j) = R[k][j]), so
    C*(p) = min_k R[k]·p and the optimal strategy at p plays the minimising row."""

    name = 'synthetic'
    assumption2 = True
    costs_meaning = 'costs[i][j] = R[k][j] for the row k strategy i plays'
    config_path = None
    round_start = 0
    spec_text = 'GF(s)'

    def __init__(self, R, candidates, labels=('R1', 'R4', 'R8')):
        self.R = np.asarray(R, dtype=float)
        self.candidates = np.asarray(candidates, dtype=float)
        self.labels = list(labels)
        K = len(self.R)
        self.game = Game(delta=np.zeros((1, 1, K), dtype=np.int32), init=np.array([True]),
                         state_names=('s',), input_names=('-',),
                         output_names=tuple(f'row{k}' for k in range(K)))
        self.spec = GR1(env_safe=np.ones((1, 1), bool), sys_safe=np.ones((1, 1, K), bool),
                        guarantees=(np.array([True]),), guarantee_names=('s',))
        self.win = np.ones(1, dtype=bool)

    def fingerprint(self):
        return game_fingerprint(self.game, self.spec)

    def synthesize(self, p):
        return Strategy.memoryless(np.array([[int(np.argmin(self.R @ np.asarray(p)))]]))

    def costs(self, strategy):
        return self.R[int(strategy.action[0, 0, 0])]

    def describe(self, strategy):
        return f'row {int(strategy.action[0, 0, 0])}'

    def details(self, strategy):
        return {}

    def optimal_costs(self, p):
        return self.costs(self.synthesize(p))

    def optimum(self, p):
        return float(np.min(self.R @ np.asarray(p, dtype=float)))

    def vertex_optimum(self):
        return self.R.min(axis=0)

    def rederive_claims(self, bundle, strategies):
        """No fields beyond the common and the linear ones."""

    def build_bundle(self, epsilon=None):
        """The bundle, as a LinearDomain builds one: strategies, C, ℓ, ε, S_i."""
        entries, rows = [], []
        for i, p in enumerate(self.candidates):
            st = self.synthesize(p)
            rows.append(self.costs(st))
            entries.append(bundles.strategy_entry(i, p, st, self.win, describe=self.describe(st),
                                                  costs=rows[-1].tolist()))
        C, ell = np.array(rows), self.vertex_optimum()
        eps_min = pt.proposition1_epsilon(C, ell, self.candidates)
        eps = eps_min if epsilon is None else float(epsilon)
        return {'schema_version': 1, 'domain': self.name, 'labels': self.labels,
                'candidates': self.candidates.tolist(), 'costs': C.tolist(),
                'vertex_optimum': ell.tolist(), 'assumption2': True, 'epsilon': eps,
                'epsilon_source': 'proposition1' if epsilon is None else 'given',
                'proposition1_epsilon': eps_min,
                'polytopes': [{'H': H.tolist(), 'b': b.tolist()}
                              for H, b in pt.halfspaces(C, ell, eps)],
                'strategies': entries, 'game': game_summary(self)}


def write_bundle(folder, domain, epsilon=None) -> str:
    """``domain.build_bundle(epsilon)`` saved as ``folder/bundle.json``."""
    path = Path(folder) / 'bundle.json'
    bundles.save(str(path), domain.build_bundle(epsilon))
    return str(path)


@pytest.fixture
def synthetic_cli(tmp_path, monkeypatch):
    """(bundle path, R, C, ell, candidates, ε): a synthetic bundle; domains.get → TableDomain."""
    R, C, ell, cand, _ = synthetic(n=3, K=15, N=3, seed=11)
    eps = pt.proposition1_epsilon(C, ell, cand)
    domain = TableDomain(R, cand)
    monkeypatch.setattr(domains, 'get', lambda name, config=None: domain)
    return write_bundle(tmp_path, domain), R, C, ell, cand, eps
