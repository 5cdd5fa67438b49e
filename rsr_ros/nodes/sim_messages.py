"""The ROS messages of the simulator's state: stamps, odometry, the map-frame pose, the
battery, the laser, the map, TF and markers (built from rsr_ros.sim values; docs/sim.md
says what each field holds)."""
from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from sensor_msgs.msg import BatteryState, LaserScan
from visualization_msgs.msg import Marker, MarkerArray

from rsr_ros.runtime import wire

try:        # TF is optional: tf2_msgs is not among the pip-installable ROS interfaces
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage
except ImportError:
    TFMessage = None

#: BatteryState.current (A; ROS: > 0 charging, < 0 discharging): Nav2's docking detects
#: charging by current > charging_threshold (0.5 A by default).
CHARGING_CURRENT_A = 1.0
DISCHARGING_CURRENT_A = -0.5
#: Variance (m², rad²) reported on amcl_pose: the sim localises by ground truth, 1 cm / 0.01 rad.
POSE_VARIANCE, YAW_VARIANCE = 1e-4, 1e-4
#: Frame of the robot's body (REP 105).
BASE_FRAME = 'base_link'
#: Frame of the floor plan.
MAP_FRAME = 'map'


def stamp(seconds: float) -> Time:
    """A ``builtin_interfaces/Time`` of ``seconds`` (simulated time)."""
    sec, nanosec = wire.stamp_parts(seconds)
    return Time(sec=sec, nanosec=nanosec)


def odometry(t: Time, frame_id: str, pose, velocity) -> Odometry:
    """The odometry pose (z = 0, yaw quaternion) and twist (linear.x, angular.z)."""
    v, w = velocity
    odom = Odometry()
    odom.header.stamp, odom.child_frame_id = t, BASE_FRAME
    odom.header.frame_id = frame_id
    odom.pose.pose.position.x, odom.pose.pose.position.y = pose.x, pose.y
    odom.pose.pose.orientation.z = math.sin(0.5 * pose.yaw)
    odom.pose.pose.orientation.w = math.cos(0.5 * pose.yaw)
    odom.twist.twist.linear.x, odom.twist.twist.angular.z = float(v), float(w)
    return odom


def amcl_pose(t: Time, truth) -> PoseWithCovarianceStamped:
    """The true pose in ``map``, as Nav2's AMCL reports one (POSE_VARIANCE, YAW_VARIANCE)."""
    amcl = PoseWithCovarianceStamped()
    amcl.header.stamp, amcl.header.frame_id = t, MAP_FRAME
    amcl.pose.pose.position.x, amcl.pose.pose.position.y = truth.x, truth.y
    amcl.pose.pose.orientation.z = math.sin(0.5 * truth.yaw)
    amcl.pose.pose.orientation.w = math.cos(0.5 * truth.yaw)
    cov = [0.0] * 36
    cov[0] = cov[7] = POSE_VARIANCE
    cov[35] = YAW_VARIANCE
    amcl.pose.covariance = cov
    return amcl


def battery_state(t: Time, bat, docked: bool) -> BatteryState:
    """The battery ``bat`` (rsr_ros.sim.battery) as a BatteryState: percentage 0..1, the
    charging status and current, health DEAD once empty, unknown quantities NaN."""
    msg = BatteryState()
    msg.header.stamp, msg.header.frame_id = t, BASE_FRAME
    msg.percentage = float(bat.fraction)
    msg.present = True
    msg.power_supply_technology = BatteryState.POWER_SUPPLY_TECHNOLOGY_LION
    msg.power_supply_health = (BatteryState.POWER_SUPPLY_HEALTH_DEAD if bat.empty_at
                               is not None else BatteryState.POWER_SUPPLY_HEALTH_GOOD)
    if bat.charging:
        msg.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_CHARGING
    elif docked:
        msg.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_FULL
    else:
        msg.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_DISCHARGING
    for field in ('voltage', 'charge', 'capacity', 'design_capacity', 'temperature'):
        setattr(msg, field, math.nan)
    msg.current = CHARGING_CURRENT_A if bat.charging else DISCHARGING_CURRENT_A
    return msg


def laser_scan(scan, range_min: float, scan_rate: float) -> LaserScan:
    """A simulated scan (rsr_ros.sim.scan) in ``base_link``."""
    msg = LaserScan()
    msg.header.stamp, msg.header.frame_id = stamp(scan.time), BASE_FRAME
    msg.angle_min = float(scan.angle_min)
    msg.angle_increment = float(scan.angle_increment)
    msg.angle_max = float(scan.angle_min + scan.angle_increment * (len(scan.ranges) - 1))
    msg.scan_time = float(1.0 / scan_rate)
    msg.range_min, msg.range_max = float(range_min), float(scan.range_max)
    msg.ranges = [float(r) for r in scan.ranges]
    return msg


def occupancy_grid(t: Time, grid: dict) -> OccupancyGrid:
    """The floor plan's grid (``OccupancyMap.grid_fields()``) in ``map``."""
    msg = OccupancyGrid()
    msg.header.stamp, msg.header.frame_id = t, MAP_FRAME
    info = grid['info']
    msg.info.resolution = float(info['resolution'])
    msg.info.width, msg.info.height = info['width'], info['height']
    msg.info.origin.position.x = info['origin']['position']['x']
    msg.info.origin.position.y = info['origin']['position']['y']
    msg.info.origin.orientation.w = 1.0
    msg.data = grid['data']
    return msg


def transforms(t: Time, odom_frame: str, pose, truth):
    """map→odom (truth ∘ odometry⁻¹) and odom→base_link (odometry) as a TFMessage
    (TFMessage must be importable)."""
    dyaw = truth.yaw - pose.yaw
    c, s = math.cos(dyaw), math.sin(dyaw)
    ox, oy = truth.x - (c * pose.x - s * pose.y), truth.y - (s * pose.x + c * pose.y)
    out = []
    for parent, child, x, y, yaw in ((MAP_FRAME, odom_frame, ox, oy, dyaw),
                                     (odom_frame, BASE_FRAME, pose.x, pose.y, pose.yaw)):
        if parent == child:
            continue
        tf = TransformStamped()
        tf.header.stamp, tf.header.frame_id, tf.child_frame_id = t, parent, child
        tf.transform.translation.x, tf.transform.translation.y = float(x), float(y)
        tf.transform.rotation.z = math.sin(0.5 * yaw)
        tf.transform.rotation.w = math.cos(0.5 * yaw)
        out.append(tf)
    return TFMessage(transforms=out)


def marker_array(dicts) -> MarkerArray:
    """A MarkerArray message from rsr_ros.sim.markers' dicts."""
    out = MarkerArray()
    for d in dicts:
        m = Marker()
        m.header.stamp = Time(**d['header']['stamp'])
        m.header.frame_id = d['header']['frame_id']
        m.ns, m.id, m.type, m.action, m.text = d['ns'], d['id'], d['type'], d['action'], d['text']
        pos = d['pose']['position']
        m.pose.position.x, m.pose.position.y, m.pose.position.z = pos['x'], pos['y'], pos['z']
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = (d['scale'][k] for k in 'xyz')
        m.color.r, m.color.g, m.color.b, m.color.a = (d['color'][k] for k in 'rgba')
        m.points = [Point(**q) for q in d['points']]
        out.markers.append(m)
    return out
