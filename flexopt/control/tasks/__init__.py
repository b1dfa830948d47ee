"""Tasks of the body QP, one concept a module: each is a residual linear in dq, written once in
CasADi (:class:`Task`). The built-ins, in the order the cost stacks them."""
from .base import Task
from .body import BodyTrackingTask, FollowTheLeaderTask
from .posture import BendingSpreadTask, DampingTask, ModuleLengthTask
from .rcm import RemoteCentreTask
from .tip import TipDirectionTask, TipOrientationTask, TipTask
from .tip_distance import TipDistanceTask
from .trocar import TrocarTask

__all__ = ["BendingSpreadTask", "BodyTrackingTask", "DampingTask", "FollowTheLeaderTask", "ModuleLengthTask",
           "RemoteCentreTask", "Task", "TipDirectionTask", "TipDistanceTask", "TipOrientationTask", "TipTask",
           "TrocarTask"]
