"""The numbers of a whole control step as compiled CasADi functions.

Three functions, chained by the names of their inputs and outputs through shared buffers:

- kinematics (:mod:`.kinematics`): the points, their Jacobians, the tip, the body at the port;
- the learned reference (sizes: mixture capacity K, grid capacity T; :mod:`.reference`): GMR,
  the LQR curve, E[L | P_tip];
- tasks and limits (:mod:`.tasks_function`): every built-in task's and limit's rows and the
  body targets, each defined once (:mod:`.tasks`, :mod:`.limits`), placed by :mod:`.priorities`.

The reference is separate because it depends on the mixture's size only, so a growing mixture
recompiles that small function alone. Sizes are the functions' only constants: every other
number (body indices' distances, model parameters, settings) is an input, so one compiled
library serves every robot and setting of a size. Generated as C and compiled once per machine
(:mod:`flexopt.compiled`); CasADi's virtual machine runs the same functions without a compiler
(or with ``settings.compiled = False``). Units: m, rad, s.
"""
from __future__ import annotations

import math
from functools import lru_cache, partial

import casadi as ca
import numpy as np

from ..compiled import Buffered, compile_c
from ..robot import Robot
from ..robot.robot import StepKinematics
from .context import Outputs, robot_constants
from .kinematics import kinematics_function, safety_function
from .limits import rate_bounds
from .orientation import TipTurn, rotation_step
from .reference import GMR_REG, LearnedPath, model_function
from .step_state import StepNumbers
from .settings import ControllerSettings
from .targets import BodyTargets
from .tasks.posture import step_scale
from .tasks_function import tasks_function
from .timing import StepTimer
from ..learning.lqr import LQRResult


def capacities(n_components: int, n_grid: int) -> tuple[int, int]:
    """The padded sizes (K, T) that serve K components and a grid of T points: powers of two from
    8 for the mixture, multiples of 16 for the grid (few sizes to compile, at most 2x the work)."""
    return max(8, 1 << (n_components - 1).bit_length()), 16 * -(-n_grid // 16)


@lru_cache(maxsize=128)
def _compiled(fun: ca.Function, compile_to_c: bool) -> ca.Function:
    return compile_c(fun) if compile_to_c else fun


class CompiledStep:
    """The step functions of one controller (robot, settings, controlled points), with the mixture
    padded to the current capacity, chained through shared buffers so that a step copies only what
    it returns. Not thread-safe (buffers): one per controller."""

    #: Parameters of the tasks function that are settings (by the same name).
    SETTINGS_PARAMS = ("lateral_weight", "length_weight", "distance_weight", "damping", "tube_bound",
                       "shape_weight", "trocar_slip")

    def __init__(self, robot: Robot, settings: ControllerSettings, sigma: np.ndarray, nominal_length: float,
                 safety: np.ndarray = ()):
        self.robot, self.settings = robot, settings
        self.layout = layout = robot.layout
        self.sigma = np.asarray(sigma, float)
        self.safety = np.asarray(safety, float)
        self.nominal_length = nominal_length
        self.ds = settings.ds or robot.rest_length / 5
        self._c = settings.compiled
        self._offsets = nominal_length * (layout.n_modules - self.sigma)
        self._min_offset = float(self._offsets.min()) if len(self.sigma) else np.inf
        key = tuple(self.sigma.tolist())
        safety_key = tuple(self.safety.tolist())
        self._kin = kin = Buffered(_compiled(kinematics_function(layout, key, safety_key), self._c))
        # the safety points (the point limits'), evaluated only at the steps that need them
        self._safety_fun = (Buffered(_compiled(safety_function(layout, key, safety_key), self._c))
                            if safety_key else None)
        #: each safety point's fraction of each module (Layout.distance's, made once)
        self.safety_fraction = np.clip(self.safety[:, None] - np.arange(layout.n_modules)[None, :], 0.0, 1.0)
        self._carrier_now: np.ndarray | None = None
        tasks = tasks_function(layout, key, settings.polygon_sides,
                               0 if robot.actuation is None else robot.actuation.chambers)
        self._shapes, self.row_layout = tasks.shapes, tasks.layout
        fun = _compiled(tasks.function, self._c)
        shared = {name: np.zeros(fun.nnz_in(fun.index_in(name))) for name in ("on_curve", "sig", "prec", "learned")}
        self._delta = np.zeros(len(self.sigma))
        bind = {name: kin.output(name) for name in kin.names_out if name in fun.name_in()}
        bind.update(shared, q=kin.arg("q"), sigma_t=kin.arg("sigma_t"), delta=self._delta)
        self._carrier = None
        if layout.arm is not None:  # the arm's numbers (Pinocchio), shared by both functions
            self._carrier = bind["carrier"] = kin.arg("carrier")
        self._tasks = Buffered(fun, args=bind)
        self._shared = shared
        self._values = values = dict(robot_constants(robot), nominal_length=nominal_length, lower=robot.lower,
                                     upper=robot.upper,
                                     **{name: getattr(settings, name) for name in self.SETTINGS_PARAMS})
        if robot.arm is not None:
            values["arm_lever"] = robot.arm.shaft_length + layout.n_modules * nominal_length
        for name in self._tasks.names_in:
            if name in values:
                self._tasks.arg(name)[:] = values[name]
            elif name not in bind and name not in ("gain_dt", "L_tip", "tip_step", "rate", "tip_rotation"):
                raise AssertionError(f"tasks function input {name!r} has no source")
        # where the kinematic outputs lie in the kinematics function's block, with their shapes
        n, n_dof = len(self.sigma), layout.n_dof
        shapes = {"P": (n, 3), "J": (n, 3, n_dof), "tip": (3,), "J_tip": (3, n_dof), "axis": (3,), "tangent": (n, 3),
                  "p_t": (3,), "R_t": (3, 3), "J_t": (3, n_dof), "R_tip": (3, 3), "W_tip": (3, n_dof),
                  "P_safety": (len(self.safety), 3), "J_safety": (len(self.safety), 3, n_dof)}
        self._kin_views = [kin.slices[name] + (shapes[name],) for name in
                           ("P", "J", "tip", "J_tip", "axis", "tangent", "p_t", "R_t", "J_t", "R_tip", "W_tip")]
        self._safety_views = ([self._safety_fun.slices[name] + (shapes[name],) for name in ("P_safety", "J_safety")]
                              if self._safety_fun is not None else [])
        # the tasks function's outputs in its block: (start, stop, numpy shape)
        self._rows_layout = {name: self._tasks.slices[name] + (self._shapes[name],) for name in self._tasks.names_out}
        #: the tasks function's per-step inputs (written in place at every step)
        self._step_inputs = tuple(self._tasks.arg(name) for name in ("gain_dt", "L_tip", "tip_step", "tip_rotation",
                                                                     "rate"))
        self._models: dict[tuple[int, int], Buffered] = {}
        self._rates: tuple[float, np.ndarray] | None = None
        self._crossing = False

    def set_chamber_range(self, low: float, high: float) -> None:
        """The range (m) the chamber rows hold each actuator's length in (limits.chambers)."""
        self._tasks.arg("chamber_low")[:], self._tasks.arg("chamber_high")[:] = low, high

    def _model(self, k: int, t: int) -> Buffered:
        if (k, t) not in self._models:
            kin = self._kin
            model = Buffered(_compiled(model_function(k, t, len(self.sigma), self.settings.infinite_horizon), self._c),
                             args={"delta": self._delta, "axis": kin.output("axis"), "tip": kin.output("tip")},
                             out=self._shared)
            model.arg("gmr_reg")[0], model.arg("length_scale")[0], model.arg("R")[0] = (
                GMR_REG, self.robot.rest_length, self.settings.R)
            model.arg("covs").reshape(k, 16)[:] = np.eye(4).ravel()  # padding: any SPD covariance
            ma = model.args
            # the inputs a step writes, as the views it writes them through (made once)
            model.views = (ma[0], ma[1].reshape(k, 4), ma[2].reshape(k, 16), ma[3])
            self._models[(k, t)] = model
        return self._models[(k, t)]

    def prepare(self, max_components: int) -> None:
        """Compile (or load) now every model size that mixtures of up to ``max_components``
        components can need on this robot, so that no compilation happens inside a control loop
        (a new size otherwise compiles, about a second, at the step that first needs it)."""
        robot = self.robot
        longest = max(robot.max_insertion, 0.0) + robot.n_modules * robot.max_length
        k_max, t_max = capacities(max_components, max(2, int(np.ceil(longest / self.ds)) + 1))
        k = 8
        while k <= k_max:  # the capacities: 8, 16, ... (capacities())
            for t in range(16, t_max + 1, 16):
                self._model(k, t)
            k *= 2

    def _grid(self, tip_distance: float, whole_path: bool) -> tuple[int, float, bool]:
        """(points, step, whether the grid is used) of the LQR grid from the trocar to the tip
        (np.linspace(0, tip_distance, n) in spacing): used while the tip is inside and a
        controlled point is (or, ``whole_path``, in any case)."""
        # a point is inside when delta_i = tip_distance - offset_i > 0 (self._delta), i.e. for the
        # smallest offset (the same rounded difference: rounding is monotonic)
        active = tip_distance > 0 and (whole_path or tip_distance - self._min_offset > 0)
        n_grid = max(2, math.ceil(tip_distance / self.ds) + 1) if active else 2
        return n_grid, (tip_distance / (n_grid - 1) if active else self.ds), active

    def _evaluate_model(self, q: np.ndarray, priors, means, covariances, whole_path: bool = False,
                        reference: bool = True) -> tuple[Buffered | None, int, bool, float]:
        """The kinematics and (``reference``) the learned reference at q (rad, m) with this
        mixture: (the model function evaluated or None, grid points, grid used, tip distance)."""
        tip_distance = self.layout.tip_distance(q)
        np.subtract(tip_distance, self._offsets, out=self._delta)
        n_grid, ds, active = self._grid(tip_distance, whole_path)
        kin = self._kin
        kin.args[0][:] = q
        sigma_t = self.layout.trocar_sigma(q)
        if self._carrier is None:
            self._crossing = sigma_t is not None
            kin.args[1][0] = 0.0 if sigma_t is None else sigma_t
        else:  # the port's rows hold always: on the body crossing it, else on the shaft's line
            self._crossing = True
            self._carrier_now = self.robot.carrier_inputs(q)[0]  # the arm's frames of q (never modified)
            self._carrier[:] = self._carrier_now
            kin.args[1][0] = -1.0 if sigma_t is None else sigma_t
        kin.evaluate()
        if not reference:
            return None, n_grid, active, tip_distance
        k_count = len(priors)
        k_cap, t_cap = capacities(k_count, n_grid)
        model = self._model(k_cap, t_cap)
        m_priors, m_means, m_covs, m_grid = model.views
        m_priors[:k_count] = priors
        m_priors[k_count:] = 0.0  # log 0 = -inf: no responsibility
        m_means[:k_count] = means
        m_covs[:k_count] = covariances.reshape(k_count, 16)
        m_grid[0], m_grid[1] = n_grid, ds
        model.evaluate()
        return model, n_grid, active, tip_distance

    def __call__(self, q: np.ndarray, dt: float, tip_step: np.ndarray, priors: np.ndarray,
                 means: np.ndarray, covariances: np.ndarray, timer: StepTimer | None = None,
                 reference: bool = True, turn: TipTurn | None = None) -> StepNumbers:
        """The numbers of the step at q (rad, m) over dt (s) for the tip step v dt (m), with the
        mixture (priors, means (K, 4), covariances (K, 4, 4)) of a valid model; ``timer``: clock
        the parts (kinematics and reference as "model", then "tasks"); ``reference=False``: skip
        the learned reference (GMR, LQR), for a controller that uses the kinematics and the
        trocar rows only; ``turn``: the orientation command, whose rotation of this step
        (orientation.rotation_step, from the tip's frame at q) the orientation rows ask for."""
        model, n_grid, active, tip_distance = self._evaluate_model(q, priors, means, covariances,
                                                                   reference=reference)
        if timer:
            timer.lap("model")
        gain_dt, l_tip, step, rotation, rate = self._step_inputs
        gain_dt[0] = min(self.settings.gain * dt, 1.0)
        l_tip[0] = tip_distance
        step[:] = tip_step
        if turn is None:
            rotation[:] = 0.0
        else:
            tip_frame = self._kin.output("R_tip").reshape(3, 3)
            rotation[:] = rotation_step(tip_frame, turn, dt, self.settings.turn_rate)
        if self._rates is None or self._rates[0] != dt:
            self._rates = (dt, rate_bounds(self.layout, self.settings, dt))
            rate[:] = self._rates[1]
        self._tasks.evaluate()
        numbers = self._numbers(model, n_grid, active, tip_distance)
        if timer:
            timer.lap("tasks")
        return numbers

    def _numbers(self, model: Buffered | None, n_grid: int, active: bool, tip_distance: float) -> StepNumbers:
        n = len(self.sigma)
        block = self._kin.block.copy()  # one copy of every kinematic output, read through views
        P, J, tip, J_tip, axis, tangent, p_t, R_t, J_t, R_tip, W_tip = [
            block[a:b].reshape(shape) for a, b, shape in self._kin_views]
        step_kin = StepKinematics(P, J, tip, J_tip, axis, R_t, p_t, J_t, tangent, R_tip, W_tip)
        rows = Outputs(self._tasks.block.copy(), self._rows_layout)
        safety = None
        if self._safety_fun is not None:  # evaluated if asked for, at this q
            safety = partial(self._safety_points, self._kin.args[0].copy(), self._carrier_now)
        if model is None:
            return StepNumbers(step_kin, rows, None, self._crossing, tip_distance, safety)
        curve_s, curve, mean_path = self._curve(model, n_grid, active, tip_distance, ("curve",))
        targets = BodyTargets(self.sigma, self._delta.copy(), P, J, rows["target"], rows["covariance"].reshape(n, 3, 3),
                              rows["error"], rows["mahalanobis"], rows["weight"], rows["V"], curve_s, curve["curve"],
                              mean_path, tangent, tip_distance, float(self._shared["learned"][0]))
        return StepNumbers(step_kin, rows, targets, self._crossing, tip_distance, safety)

    def step_scale(self) -> np.ndarray:
        """D (n_dof,) of the damping task (tasks.posture.step_scale) with this controller's L0 and
        arm lever, m."""
        return step_scale(self.layout, np.ones(self.layout.n_dof), self._values["length_scale"],
                          lambda: self._values["arm_lever"])

    def safety_points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(P (S, 3) m, J (S, 3, n_dof)) of the safety points at q, or None without any."""
        if self._safety_fun is None:
            return None
        return self._safety_points(q, self.robot.carrier_inputs(q)[0] if self.layout.arm is not None else None)

    def _safety_points(self, q: np.ndarray, carrier: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(P (S, 3) m, J (S, 3, n_dof)) of the safety points at q (with the arm's ``carrier``
        input of q)."""
        fun = self._safety_fun
        fun.args[0][:] = q
        if carrier is not None:
            fun.args[2][:] = carrier
        fun.evaluate()
        block = fun.block.copy()
        (a, b, p_shape), (c, d, j_shape) = self._safety_views
        return block[a:b].reshape(p_shape), block[c:d].reshape(j_shape)

    @staticmethod
    def _curve(model: Buffered, n_grid: int, active: bool, tip_distance: float,
               names: tuple[str, ...] = ("curve", "curve_dx", "curve_u")):
        """(grid s (S,), {name: (S, 3)} of ``names`` (curve, curve_dx, curve_u), GMR mean (S, 3)) of
        the reference."""
        if not active:
            return np.zeros(1), {name: np.zeros((1, 3)) for name in names}, np.zeros((1, 3))
        block = model.block.copy()
        ds = tip_distance / (n_grid - 1)
        curve_s = ds * np.arange(n_grid)
        curve_s[-1] = tip_distance  # as np.linspace(0, tip_distance, n_grid)
        slices = model.slices
        a, b = slices["curve"]
        t_cap = (b - a) // 3
        out = {}
        for name in names:
            a, b = slices[name]
            out[name] = block[a:b].reshape(t_cap, 3)[:n_grid]
        a, b = slices["gmr_mean"]
        return curve_s, out, block[a:b].reshape(t_cap, 3)[:n_grid]

    def learned_path(self, q: np.ndarray, priors: np.ndarray, means: np.ndarray,
                     covariances: np.ndarray) -> LearnedPath:
        """The learned mean path (paper §6.2) from the port to the tip's distance at q, for the
        mixture given: the reference's LQR curve, as a function of the distance (m) -> point (m)."""
        model, n_grid, _, tip_distance = self._evaluate_model(q, priors, means, covariances, whole_path=True)
        axis = self._kin.output("axis").copy()
        if tip_distance <= 0:
            return LearnedPath(None, axis)
        curve_s, curve, _ = self._curve(model, n_grid, True, tip_distance)
        result = LQRResult(curve_s, curve["curve"], curve["curve_dx"], curve["curve_u"][:-1],
                           np.zeros((n_grid - 1, 3, 6)))
        return LearnedPath(result, axis)
