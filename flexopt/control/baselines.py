"""The paper's controllers, kept to compare against: Algorithm 3 as printed (``pinv``), the
closest-point baseline (``closest``, §6.1) and the tip IK with no body control (``ik``).
Units: q in rad and m, tip velocity in m/s, dt in s."""
from __future__ import annotations

import dataclasses

import numpy as np

from .base import Controller, StepResult, trocar_residual
from .orientation import orientation_error, orientation_rows
from .state import ControllerState
from .stepfunction import StepNumbers
from .targets import BodyTargets, desired_distances


def primary_task(numbers: StepNumbers, v: np.ndarray, dt: float, turn) -> tuple[np.ndarray, np.ndarray]:
    """(J, target) of the primary task: the tip step, stacked with the orientation rows when a
    command is given (the orientation is as primary as the position for a pseudo-inverse)."""
    jac, target = numbers.kinematics.tip_jacobian, v * dt
    rows = orientation_rows(numbers, turn)
    if rows is not None:
        jac, target = np.vstack([jac, rows[0]]), np.concatenate([target, rows[1]])
    return jac, target


class IKController(Controller):
    """Minimal-norm IK of the tip alone, dq = J^+ v dt (with an orientation command, of the tip's
    pose): the floor with no body control."""

    name = "ik"
    uses_reference = False

    def _step(self, state, v, planned=False):
        dt, turn = state.dt, state.turn
        if turn is None:  # the tip alone: the kinematics, without the tasks function
            jac = state.kinematics.tip_jacobian
            dq = np.linalg.pinv(jac) @ (v * dt)
            return StepResult(dq, float(np.linalg.norm(jac @ dq - v * dt)), status="unconstrained")
        numbers = self.evaluate(state)
        jac, target = primary_task(numbers, v, dt, turn)
        dq = np.linalg.pinv(jac) @ target
        tip_jac = numbers.kinematics.tip_jacobian
        return StepResult(dq, float(np.linalg.norm(tip_jac @ dq - v * dt)), status="unconstrained",
                          orientation_error=orientation_error(numbers, turn, dq))


class PinvController(Controller):
    """The paper's RBBC, Algorithm 3 as printed: dq = J^+ theta + mean_i (I - J^+ J) J_i^+ V_i,
    no limit handling (the simulator enforces physics). V_i from :mod:`flexopt.control.targets`."""

    name = "pinv"

    def _displacements(self, q, dt, numbers: StepNumbers) -> tuple[np.ndarray, np.ndarray, BodyTargets | None]:
        t = numbers.targets
        return t.J, t.V, t

    def _step(self, state, v, planned=False):
        q, dt, turn = state.q, state.dt, state.turn
        numbers = self.evaluate(state)
        jacs, disp, targets = self._displacements(q, dt, numbers)
        jac, target = primary_task(numbers, v, dt, turn)
        jpinv = np.linalg.pinv(jac)
        null = np.eye(self.robot.n_dof) - jpinv @ jac
        # mean_i (I - J^+ J) J_i^+ V_i, with the points' pseudo-inverses in one batched call
        dq_null = null @ np.einsum("nij,nj->i", np.linalg.pinv(jacs), disp) / len(disp)
        dq = jpinv @ target + dq_null
        if self.timer:
            self.timer.lap("pinv")
        tip_jac = numbers.kinematics.tip_jacobian
        return StepResult(dq, float(np.linalg.norm(tip_jac @ dq - v * dt)),
                          trocar_residual=trocar_residual(numbers, dq), status="unconstrained", targets=targets,
                          orientation_error=orientation_error(numbers, turn, dq))


class ClosestController(PinvController):
    """The paper's closest-point baseline (§6.1): each control point is attracted to the nearest
    demonstrated point in the 4-D [L, P] space (the tip samples, and the initial backbone); no
    statistical model and no LQR. The same null-space merge as ``pinv``."""

    name = "closest"
    uses_reference = False  # its targets are demonstrations, not the model's regression

    def reset(self, q0) -> None:
        super().reset(q0)
        points, s = self.robot.backbone(self.robot.check_q(q0, "q0"), self.robot.radius / 2)
        self._demos = np.zeros((max(1024, 2 * len(s)), 4))
        self._n_demos = len(s)
        self._demos[:len(s)] = np.column_stack([s, points])

    def state(self) -> ControllerState:
        demos = self._demos[:self._n_demos].copy() if self.model is not None else None
        return dataclasses.replace(super().state(), demos=demos)

    def restore(self, state: ControllerState) -> None:
        super().restore(state)
        if state.model is not None:
            demos = np.asarray(state.demos, float).reshape(-1, 4)
            # the same doubling capacity as reset and _learn, so nothing else changes
            self._demos = np.zeros((max(1024, 2 * len(demos)), 4))
            self._demos[:len(demos)] = demos
            self._n_demos = len(demos)

    def observe(self, state):
        xi = super().observe(state)
        if self._n_demos == len(self._demos):
            self._demos = np.vstack([self._demos, np.zeros_like(self._demos)])
        self._demos[self._n_demos] = xi  # the demonstrations are the tip samples
        self._n_demos += 1
        return xi

    def _displacements(self, q, dt, numbers):
        kin = numbers.kinematics
        P, J = kin.P, kin.J
        delta = desired_distances(self.layout, q, self.sigma, self.nominal_length)
        demos = self._demos[:self._n_demos]
        query = np.column_stack([delta, P])
        # |x - d|^2 = |d|^2 - 2 x.d + |x|^2, the last the same for every d: one product per step
        # instead of an (N, demos, 4) difference array
        score = np.einsum("ij,ij->i", demos, demos)[None, :] - 2.0 * query @ demos.T
        nearest = demos[np.argmin(score, axis=1), 1:]
        V = min(self.settings.gain * dt, 1.0) * (nearest - P)
        return J, V, None
