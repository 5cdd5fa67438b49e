"""``python -m rsr_ros`` runs the ``rsr`` command line."""
import sys

from rsr_ros.apps.cli import main

sys.exit(main())
