"""A user's constraint g(q) or error e(q) and its Jacobian at q, however it is written
(:mod:`flexopt.control.protocol`): a CasADi definition (called with a symbol q, it returns SX) is
differentiated by CasADi's automatic differentiation into one function [g, dg/dq]; a numpy one by
its ``jacobian(robot, q)`` when it has one, else by central finite differences. Units: g's own
(m, rad) per unit of q.

A CasADi definition is traced once per object and robot, the first time it is linearised (its
first step): the function holds the numbers its attributes had then, and a later change of an
attribute (a radius, a centre) changes nothing. A numpy definition is called at every step and
follows its attributes. To change a CasADi limit's or task's parameter, remove it
(``remove_limit``/``remove_task``) and add a new object: the trace is kept on the object, so
adding the same one again keeps the old numbers.
"""
from __future__ import annotations

import threading

import casadi as ca
import numpy as np

from ..compiled import Buffered
from ..errors import InputError

#: Relative step of the central finite differences of a numpy constraint or error (in q's units).
FD_STEP = 1e-6


class _Linearised:
    """An object's g (or e) and its Jacobian at q: a CasADi function by AD when the definition is
    symbolic, else numpy with the object's ``jacobian`` or central finite differences."""

    def __init__(self, obj, method: str, robot):
        self.obj, self.method, self.name = obj, method, str(getattr(obj, "name", type(obj).__name__))
        #: [g, dg/dq] of a symbolic definition, and g alone (the check after a step,
        #: correction.hold); None for numpy
        self.function, self._value_function = self._symbolic(robot)
        self._local = threading.local()  # through buffers (~1 us a call instead of ~30), per thread

    def _symbolic(self, robot) -> tuple[ca.Function | None, ca.Function | None]:
        q = ca.SX.sym("q", robot.n_dof)
        try:
            out = getattr(self.obj, self.method)(robot, q)
        except Exception:  # a numpy definition that cannot take a symbol
            return None, None
        items = (out.ravel().tolist() if isinstance(out, np.ndarray) and out.dtype == object
                 else list(out) if isinstance(out, (list, tuple)) else ())
        if any(isinstance(x, ca.SX) for x in items):  # an array of expressions
            out = ca.vertcat(*items)
        if not isinstance(out, ca.SX):
            return None, None
        g = ca.densify(ca.vec(out))
        return (ca.Function(f"flexopt_{self.method}", [q], [g, ca.densify(ca.jacobian(g, q))]),
                ca.Function(f"flexopt_{self.method}_value", [q], [g]))

    def __call__(self, robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(g (k,), dg/dq (k, n_dof)) at q."""
        if self.function is not None:
            pair = getattr(self._local, "pair", None)
            if pair is None:
                pair = self._local.pair = Buffered(self.function)
            g, jac = pair(q)
            # fresh arrays: the buffers are overwritten by the next call (jac: column-major)
            return g.copy(), jac.reshape(len(q), len(g)).T.copy()
        g = self._value(robot, q)
        jacobian = getattr(self.obj, "jacobian", None)
        if callable(jacobian):
            jac = np.atleast_2d(np.asarray(jacobian(robot, q.copy()), float))
        else:
            jac = np.empty((len(g), len(q)))
            for j in range(len(q)):
                step = FD_STEP * max(1.0, abs(float(q[j])))
                up, down = q.copy(), q.copy()
                up[j] += step
                down[j] -= step
                jac[:, j] = (self._value(robot, up) - self._value(robot, down)) / (2 * step)
        if jac.shape != (len(g), len(q)):
            raise InputError(f"{self.name!r}: jacobian must return shape ({len(g)}, {len(q)}), got {jac.shape}")
        return g, jac

    def value(self, robot, q: np.ndarray) -> np.ndarray:
        """g (k,) at q alone, without its Jacobian's finite differences."""
        if self._value_function is None:
            return self._value(robot, q)
        values = getattr(self._local, "values", None)
        if values is None:
            values = self._local.values = Buffered(self._value_function)
        return values(q)[0].copy()

    def _value(self, robot, q: np.ndarray) -> np.ndarray:
        return np.atleast_1d(np.asarray(getattr(self.obj, self.method)(robot, q.copy()), float)).ravel()


def linearised(obj, method: str, robot) -> _Linearised:
    """The object's linearisation for ``robot``, made once (kept on the object: a CasADi
    definition keeps the attributes of its first call)."""
    cache = obj.__dict__.setdefault("_flexopt_linearised", {})
    if id(robot) not in cache:
        cache[id(robot)] = (robot, _Linearised(obj, method, robot))  # (the robot kept alive with its id)
    return cache[id(robot)][1]
