"""The service-robot domain of paper §V-A (docs/service_robot.md): the knowledge game
(``game``), the domain object with its costs, synthesis and bundle (``domain``), the
battery (``battery``) and sensing (``sensing``) models, the floor plan (``floorplan``),
exact synthesis by the knowledge DP (``knowledge_dp``) and the scaling benchmark's rooms
(``apartment``)."""
from rsr_ros.domains.service_robot.domain import ServiceRobot, ServiceRobotRobust
from rsr_ros.domains.service_robot.game import (FOUND, HERE, INPUTS, NONE, NOT_HERE, PHASES,
                                                PremiseWarning, RETURN, SEARCH)

__all__ = ['FOUND', 'HERE', 'INPUTS', 'NONE', 'NOT_HERE', 'PHASES', 'PremiseWarning',
           'RETURN', 'SEARCH', 'ServiceRobot', 'ServiceRobotRobust']
