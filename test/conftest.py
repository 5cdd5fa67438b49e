"""Test-wide settings: ROS discovery stays on this host; each test process has its own domain."""
import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# Distinct per test process (pytest-xdist workers, parallel CI jobs); 1..100 are valid ids.
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ.setdefault('MPLBACKEND', 'Agg')
