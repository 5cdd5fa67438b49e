"""The closed loop on a full ROS 2 install: sim, belief, switcher and recorder nodes.

    ros2 launch rsr_ros rsr_ros.launch.py [use_sim_time:=true]

Each node reads its parameters from ``share/rsr_ros/config/<node>.yaml``; the switcher
subscribes the belief and the sim's odom, battery and observations and sends the sim its
goals (docs/ros.md).  launch_ros is part of every ROS 2 desktop install, not of PyPI.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: The nodes of the closed loop, each with its params file config/<name>.yaml.
NODES = ('sim_node', 'belief_node', 'switcher_node', 'recorder_node')


def generate_launch_description():
    """sim_node, belief_node, switcher_node and recorder_node on simulated time."""
    config = os.path.join(get_package_share_directory('rsr_ros'), 'config')
    use_sim_time = LaunchConfiguration('use_sim_time')
    # no name override: each params file is keyed by the node's own name (recorder_node's
    # node is called 'recorder')
    nodes = [Node(package='rsr_ros', executable=name, output='screen',
                  parameters=[os.path.join(config, f'{name}.yaml'),
                              {'use_sim_time': use_sim_time}])
             for name in NODES]
    return LaunchDescription([
        DeclareLaunchArgument('use_sim_time', default_value='true',
                              description='follow /clock from sim_node'),
        *nodes,
    ])
