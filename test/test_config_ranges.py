"""Configs checked for physics (issue 19, item 5): every physical parameter of every
domain config and of the simulator has its range, and a value outside it is a ConfigError
(exit 2) naming the field, never a warning and a number computed from it.
"""
import copy
import os

import pytest
import yaml

from rsr_ros.apps.cli import main as rsr
from rsr_ros.apps.experiments.uam import Setup
from rsr_ros.domains.config import config_dir
from rsr_ros.domains.service_robot import ServiceRobot, ServiceRobotRobust
from rsr_ros.domains.uam import UAM
from rsr_ros.errors import ConfigError
from rsr_ros.sim.config import SimConfig


def packaged(name: str) -> dict:
    with open(os.path.join(config_dir(), name), encoding='utf-8') as f:
        return yaml.safe_load(f)


def changed(cfg: dict, path: str, value) -> dict:
    """A copy of ``cfg`` with the dotted ``path`` set to ``value``."""
    out = copy.deepcopy(cfg)
    *parents, key = path.split('.')
    node = out
    for part in parents:
        node = node[part]
    node[key] = value
    return out


def write(folder, cfg: dict, name: str = 'bad.yaml') -> str:
    """``cfg`` as a YAML file in ``folder`` (the robot's URDF path made absolute)."""
    cfg = copy.deepcopy(cfg)
    if 'robot' in cfg:
        cfg['robot']['urdf'] = os.path.join(config_dir(), cfg['robot']['urdf'])
    path = os.path.join(str(folder), name)
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump(cfg, f)
    return path


def refused(build, needle: str) -> None:
    with pytest.raises(ConfigError) as info:
        build()
    assert needle in str(info.value), str(info.value)


#: service_robot*.yaml: (dotted key, a value out of its range, the field the error names).
#: ``sim``: the simulator reads the key too (rsr_ros.sim.config), and refuses it as well.
SERVICE_ROBOT = [
    ('floorplan.size', [0.0, 6.0], 'floorplan.size (x)', True),
    ('floorplan.wall_thickness', 0.0, 'floorplan.wall_thickness', True),
    ('floorplan.wall_height', -0.5, 'floorplan.wall_height', True),
    ('floorplan.door_width', 0.0, 'floorplan.door_width', True),
    ('floorplan.corridor.x', [3.0, 12.5], 'floorplan.corridor x', True),
    ('floorplan.rooms.R1.x', [-1.0, 3.0], 'floorplan.rooms.R1 x', True),
    ('robot.wheel_radius', 0.0, 'robot.wheel_radius', True),
    ('robot.wheel_separation', -0.16, 'robot.wheel_separation', True),
    ('robot.max_speed', 0.0, 'robot.max_speed', True),
    ('robot.nav_speed', 0.0, 'robot.nav_speed', True),
    ('robot.radius', 0.0, 'robot.radius', True),
    ('battery.capacity', 0.0, 'battery.capacity', True),
    ('battery.drain_per_metre', -7.0, 'battery.drain_per_metre', True),
    ('battery.drain_per_second', -0.02, 'battery.drain_per_second', True),
    ('battery.charge_per_second', 0.0, 'battery.charge_per_second', True),
    ('battery.resolution', 0.0, 'battery.resolution', False),
    ('battery.charge_step', -2.0, 'battery.charge_step', False),
    ('battery.reserve', -5.0, 'battery.reserve', False),
    ('battery.idle_drain', -0.02, 'battery.idle_drain', False),
    ('sensing.missed_detection', 1.5, 'sensing.missed_detection', False),
    ('sensing.max_misses', -1, 'sensing.max_misses', False),
    ('candidates', [[0.7, 0.4, -0.1]] * 3, 'candidates[0]', False),
]


@pytest.mark.parametrize('key, value, field, sim', SERVICE_ROBOT,
                         ids=[row[0] for row in SERVICE_ROBOT])
def test_every_service_robot_parameter_has_its_range(tmp_path, key, value, field, sim):
    cfg = changed(packaged('service_robot_robust.yaml'), key, value)
    path = write(tmp_path, cfg)
    refused(lambda: ServiceRobotRobust.from_config(path), field)
    if sim:
        refused(lambda: SimConfig.load(path), field)


@pytest.mark.parametrize('key, value, field', [
    ('robot.nav_speed', 0.3, 'robot.nav_speed must be <= 0.22'),     # faster than it drives
    ('floorplan.door_width', 0.2, 'floorplan.door_width 0.2 m does not let the robot'),
])
def test_parameters_that_contradict_each_other(tmp_path, key, value, field):
    path = write(tmp_path, changed(packaged('service_robot.yaml'), key, value))
    refused(lambda: ServiceRobot.from_config(path), field)


def test_a_negative_drain_is_exit_2_naming_the_field(tmp_path, capsys):
    """The issue's probe: `drain_per_metre: -7.0` gave C* = 53.41 with only a warning."""
    cfg = changed(packaged('service_robot.yaml'), 'battery.drain_per_metre', -7.0)
    path = write(tmp_path, cfg)
    assert rsr(['optimum', '--config', path, '--p', '0.7,0.1,0.2']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'battery.drain_per_metre must be >= 0, got -7.0' in err[0], err


#: uam.yaml: (dotted key, a value out of its range, the field the error names).
UAM_FIELDS = [
    ('hub.max_requests', 0, 'hub.max_requests'),
    ('hub.max_landings', 0, 'hub.max_landings'),
    ('hub.landing_minutes', 0, 'hub.landing_minutes'),
    ('hub.age_cap', 0, 'hub.age_cap'),
    ('hub.diversion_minutes', -1.0, 'hub.diversion_minutes'),
    ('candidates', [[0.5, 0.5, 0.5, -0.5]], 'candidates[0]'),
    ('search.weight_step', 0.0, 'search.weight_step'),
    ('search.patience', [0], 'search.patience'),
    ('search.cost_grid', 0.0, 'search.cost_grid'),
    ('exact.d_start', 0, 'exact.d_start'),
    ('exact.tolerance', -1e-6, 'exact.tolerance'),
    ('exact.stall_tolerance', -0.001, 'exact.stall_tolerance'),
    ('exact.stall_steps', 0, 'exact.stall_steps'),
    ('exact.growth', -0.5, 'exact.growth'),
    ('exact.worst_case_cap', 0, 'worst_case_cap'),
]


@pytest.mark.parametrize('key, value, field', UAM_FIELDS, ids=[row[0] for row in UAM_FIELDS])
def test_every_uam_parameter_has_its_range(tmp_path, key, value, field):
    path = write(tmp_path, changed(packaged('uam.yaml'), key, value))
    refused(lambda: UAM.from_config(path), field)


EXPERIMENT = [
    ('minutes', 0, 'experiment.minutes'),
    ('runs', 0, 'experiment.runs'),
    ('seed', -1, 'experiment.seed'),
    ('window', 0, 'experiment.window'),
    ('initial', 9, 'experiment.initial'),
    ('change_at', 0, 'experiment.change_at'),
    ('changed', [0.5, 0.5, 0.5, -0.5], 'experiment.changed'),
    ('forgetting', 0.0, 'experiment.forgetting'),
    ('prior', [1.0, 1.0, 0.0, 1.0], 'experiment.prior'),
]


@pytest.fixture(scope='module')
def uam_candidates():
    return UAM.from_config().candidates


@pytest.mark.parametrize('key, value, field', EXPERIMENT, ids=[row[0] for row in EXPERIMENT])
def test_every_uam_experiment_parameter_has_its_range(uam_candidates, key, value, field):
    experiment = changed(packaged('uam.yaml')['experiment'], key, value)
    refused(lambda: Setup(experiment, uam_candidates), field)


#: The simulator's own parameters (config/sim_node.yaml, SimParams).
SIM = [
    ('time_step', 0.0), ('physics_substeps', 0), ('missed_detection', 1.5),
    ('false_alarm', -0.1), ('sensing_range', 0.0), ('sensor_height', 0.0),
    ('dock_radius', 0.0), ('encoder_noise', 1.0), ('scan_rate', -1.0), ('scan_rays', 0),
    ('scan_range', 0.0), ('fail_abort', 1.5), ('fail_detour', -0.1), ('fail_stall', 2.0),
    ('stall_duration', -1.0),
]


@pytest.mark.parametrize('key, value', SIM, ids=[row[0] for row in SIM])
def test_every_sim_parameter_has_its_range(key, value):
    extra = {'navigation': 'planner'} if key.startswith('fail_') else {}
    refused(lambda: SimConfig.load(**{key: value}, **extra), key)


def test_the_packaged_configs_are_in_range():
    for cls in (ServiceRobot, ServiceRobotRobust):
        cls.from_config()
    SimConfig.load()
    cfg = UAM.from_config()
    Setup(cfg.experiment_cfg, cfg.candidates)
