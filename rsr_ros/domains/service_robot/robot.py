"""The robot's parameters (config ``robot``): a differential drive's size and speeds.

One reader for the game (it drives at ``nav_speed``) and the simulator
(``rsr_ros.sim.config``, which builds the robot from all of them), so a physically
impossible robot is refused wherever the config is read, naming the key.
"""
from __future__ import annotations

from rsr_ros.domains.config import in_range, need, positive

#: The numeric keys of ``robot``, each > 0: metres (wheel_radius, wheel_separation,
#: radius) and metres per second (max_speed, nav_speed).
ROBOT_KEYS = ('wheel_radius', 'wheel_separation', 'max_speed', 'nav_speed', 'radius')


def check_robot(cfg: dict, where: str = 'robot') -> dict:
    """{key: value} of ROBOT_KEYS from ``cfg``, each > 0, nav_speed <= max_speed (the
    travel times assume a speed the robot can drive)."""
    values = {key: positive(cfg, key, where) for key in ROBOT_KEYS}
    in_range(values['nav_speed'], f'{where}.nav_speed', high=values['max_speed'])
    need(cfg, 'urdf', str, where)
    return values
