"""The urban-air-mobility domain of paper §V-B (docs/uam.md): the vertiport game (``game``),
the domain object with its cost and strategy search (``domain``), exact synthesis by the
occupation LP (``lp``) and the bundle (``bundle``)."""
from rsr_ros.domains.uam.domain import fifo_table, performance, UAM
from rsr_ros.domains.uam.game import HOLD, NONE

__all__ = ['fifo_table', 'HOLD', 'NONE', 'performance', 'UAM']
