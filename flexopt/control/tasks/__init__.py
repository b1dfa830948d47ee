"""Tasks of the body QP, one concept a module: each a :class:`~flexopt.control.protocol.Task`
whose rows, linear in dq, are written once in CasADi. The built-ins, in the order the cost stacks them."""
from ..protocol import Task
from .body import BodyTrackingTask, FollowTheLeaderTask
from .posture import BendingSpreadTask, DampingTask, ModuleLengthTask
from .rcm import RemoteCentreTask
from .tip import TipDirectionTask, TipOrientationTask, TipTask
from .tip_distance import TipDistanceTask
from .trocar import TrocarTask

__all__ = ["BendingSpreadTask", "BodyTrackingTask", "DampingTask", "FollowTheLeaderTask", "ModuleLengthTask",
           "RemoteCentreTask", "Task", "TipDirectionTask", "TipDistanceTask", "TipOrientationTask", "TipTask",
           "TrocarTask"]
