"""Tip orientation commands: a direction for the tip's tangent (2 degrees of freedom), a full
orientation of the tip's frame, or an angular velocity (3), and the rotation of one step toward
them (paper §6.2: "the tip of the robot is aligned with the vector tangent to the trajectory").

The tip's frame is the backbone's frame at the tip (Robot.frame(q, M)): its z axis is the unit
tangent, pointing out of the body. A step turns the frame by the rotation vector r = W_tip dq
(rad, world axes; tasks.tip). Toward a direction or an orientation the step takes the shortest
rotation that remains, capped at ``turn_rate`` dt: the command is a goal to reach, and the
remaining error is measured anew at every step (closed loop), so the linearisation's error does
not accumulate. Units: rad, rad/s, s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..validation import as_array

#: The command kinds and the rows each one constrains: the tangent has 2 degrees of freedom.
KINDS = {"direction": "direction", "orientation": "orientation", "angular_velocity": "orientation"}


@dataclass(frozen=True)
class TipTurn:
    """One step's orientation command: ``kind`` "direction" (value: the unit tangent (3,) to
    reach), "orientation" (value: the rotation matrix (3, 3) of the tip frame to reach) or
    "angular_velocity" (value: (3,) rad/s, world axes)."""

    kind: str
    value: np.ndarray

    @property
    def task(self) -> str:
        """The task whose rows it drives: "direction" (2 rows) or "orientation" (3)."""
        return KINDS[self.kind]

    @property
    def n_rows(self) -> int:
        """Rows of its task."""
        return 2 if self.task == "direction" else 3


def tip_turn(tip_direction=None, tip_orientation=None, tip_angular_velocity=None) -> TipTurn | None:
    """The orientation command of a step from the arguments of Controller.step (at most one given;
    InputError naming the argument when it is malformed), or None."""
    given = {name: value for name, value in (("tip_direction", tip_direction), ("tip_orientation", tip_orientation),
                                             ("tip_angular_velocity", tip_angular_velocity)) if value is not None}
    if not given:
        return None
    if len(given) > 1:
        raise InputError(f"give at most one of tip_direction, tip_orientation, tip_angular_velocity; got {', '.join(given)}")
    (name, value), = given.items()
    if name == "tip_direction":
        d = as_array(name, value, (3,))
        norm = float(np.linalg.norm(d))
        if abs(norm - 1.0) > 1e-6:
            raise InputError(f"tip_direction must be a unit vector, got norm {norm:.6g}")
        return TipTurn("direction", d / norm)
    if name == "tip_orientation":
        rot = as_array(name, value, (3, 3))
        if np.abs(rot.T @ rot - np.eye(3)).max() > 1e-6 or np.linalg.det(rot) < 0:
            raise InputError("tip_orientation must be a rotation matrix (orthonormal, determinant +1)")
        return TipTurn("orientation", rot)
    return TipTurn("angular_velocity", as_array(name, value, (3,)))


def remaining_rotation(tip_rotation: np.ndarray, turn: TipTurn) -> np.ndarray:
    """The rotation vector (rad, world axes) from the tip's frame (3, 3) to the command's goal: for
    a direction the shortest one (normal to the tangent); zeros for an angular velocity."""
    if turn.kind == "angular_velocity":
        return np.zeros(3)
    if turn.kind == "orientation":
        from scipy.spatial.transform import Rotation  # (on first use: ~0.1 s of import)

        return Rotation.from_matrix(turn.value @ tip_rotation.T).as_rotvec()
    t = tip_rotation[:, 2]
    axis = np.cross(t, turn.value)
    sine, cosine = float(np.linalg.norm(axis)), float(t @ turn.value)
    angle = math.atan2(sine, cosine)
    if sine < 1e-12:  # aligned (nothing to do) or opposite (any normal axis is shortest)
        return np.zeros(3) if cosine > 0 else math.pi * tip_rotation[:, 0]
    return (angle / sine) * axis


def rotation_step(tip_rotation: np.ndarray, turn: TipTurn, dt: float, turn_rate: float) -> np.ndarray:
    """The rotation vector r (rad, world axes) of one step of dt (s): toward the goal, at most
    ``turn_rate`` dt (rad/s); for an angular velocity, omega dt."""
    if turn.kind == "angular_velocity":
        return turn.value * dt
    r = remaining_rotation(tip_rotation, turn)
    angle = float(np.linalg.norm(r))
    cap = turn_rate * dt
    return r if angle <= cap else r * (cap / angle)


def turn_error(tip_rotation: np.ndarray, turn: TipTurn | None) -> float:
    """The angle (rad) left between the tip's frame and the command's goal (0 without a goal)."""
    return 0.0 if turn is None else float(np.linalg.norm(remaining_rotation(tip_rotation, turn)))


def orientation_rows(numbers, turn: TipTurn | None) -> tuple[np.ndarray, np.ndarray] | None:
    """(A (k, n_dof), b (k,)) in rad of the orientation task of ``turn`` (tasks.tip) in the step
    function's ``numbers`` (step_state.StepNumbers), or None."""
    if turn is None:
        return None
    return numbers.rows[f"{turn.task}.A"], numbers.rows[f"{turn.task}.b"]


def orientation_error(numbers, turn: TipTurn | None, dq: np.ndarray) -> float:
    """The angle (rad) left to ``turn``'s goal after dq, to first order (the tip's frame turned by
    the rotation vector W_tip dq); 0 without a command."""
    if turn is None:
        return 0.0
    from scipy.spatial.transform import Rotation  # (on first use: ~0.1 s of import)

    kin = numbers.kinematics
    turned = Rotation.from_rotvec(kin.tip_angular_jacobian @ dq).as_matrix() @ kin.tip_rotation
    return turn_error(turned, turn)
