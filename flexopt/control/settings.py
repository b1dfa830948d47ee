"""Controller settings: one plain, saveable dataclass with documented defaults (SI units)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping

from ..errors import ConfigError
from ..validation import integer, real, shown_key, unknown_key

SOLVERS = ("daqp", "osqp", "quadprog", "piqp", "clarabel", "proxqp", "highs", "cvxopt", "ecos",
           "scs", "qpalm", "qpoases", "gurobi", "mosek", "hpipm", "qpswift", "kvxopt", "sip", "jaxopt_osqp")


@dataclass
class ControllerSettings:
    """Settings shared by every controller (each uses the ones it needs).

    Learning (paper §4.2, §5.1):
        lam: DP-means splitting distance lambda, m; None = the controller's default
            (Controller.default_resolution): the body radius r for ``qp`` (the demonstrated
            geometry), the module rest length L0 for the paper's controllers.
        exact_counts: use exact per-component counts instead of the authors' update (see
            OnlineGMM); true or false.
        sample_std: standard deviation (m) of the minimum covariance Sigma_hat = sample_std^2 I of
            Algorithm 1, the spread given to one tip sample; None = the controller's default: r / 4
            for ``qp``, r / 2 for the paper's controllers. The tip is as thick as the body, so the
            places its centre visited are where the body's centre line may go: a wider Sigma_hat
            inflates the learned free space (with r, a 3-module body grazed the organ of
            obstacle-cutting; with r / 2 it kept 4.8 mm).
    Body targets (paper Algorithm 3, eq. 11):
        body_points: body indices sigma of the controlled points (dimensionless, in [0, M]);
            None = the middle and the end of every module but the tip (0.5, 1, ..., M - 0.5).
        nominal_elongation: desired elongation e of every module, dimensionless (L = L0 (1 + e));
            None = the model's nominal_elongation (paper §5: 0.4).
        R: LQR control weight (paper eq. 3), dimensionless: lengths are measured in units of L0
            inside the LQR, so the paper's R = 0.1 keeps its meaning across robot sizes.
        ds: arc-length step of the LQR grid, m; None = L0 / 5.
        infinite_horizon: use the paper's stationary eq. 9 instead of the finite-horizon LQR
            (true or false).
        gain: null-space gain toward the targets, 1/s (the displacement applied per step is
            gain * dt * w * e, w = 1 - exp(-e' Sigma^-1 e / 2) the covariance weight).
    QP (``qp`` controller):
        tube_bound: largest Mahalanobis distance of a controlled point from its target (the
            variability tube learned by GMR), dimensionless; <= 0 disables the tube.
        tube_weight: penalty on the tube slack (linear and quadratic), per unit of Mahalanobis
            distance, relative to the tracking cost measured in units of L0.
        trocar_weight: weight of the trocar residual, relative to the body tracking rows, when the
            hard trocar constraint is infeasible (dimensionless).
        trocar_slip: largest slide of the port point along the body's tangent, m (with the
            trocar, its slack weighed by trocar_weight per L0; limits.slip): the error that the
            body's bending outside the patient may cause in the distance along the manipulator,
            so in every distance the learned model is read at. 0.5 mm: the port's budget (the
            trocar error within 0.5 mm while the body is inside), a tenth of qp's sample_std on a
            20 mm body. Tighter bounds cost the length task: at 0.1 mm a module of
            obstacle-cutting shortened to 0.86 of nominal (0.97 at 0.5 mm).
        lateral_weight: weight of the follow-the-leader rows (a body point inside its tube may
            slide along the backbone, not sweep sideways), dimensionless.
        length_weight: weight of the task that pulls module lengths to nominal, dimensionless.
        distance_weight: weight of the task that drives the tip's distance from the trocar along
            the manipulator to the learned E[L | P_tip] (tasks.tip_distance), dimensionless.
        damping: weight of the step-damping task ||D dq||^2 (D = L0 on angles, 1 on lengths: the
            step in m; tasks.posture), dimensionless. (Not the plant's damping, a rate in 1/s.)
        explored_rule: hold the body to the explored path (true or false; hard, slacked only when
            infeasible):
            every safety point inside the patient, one body radius or more behind the tip, stays
            within explored_delta of the polyline of the tip's past positions. Off by default
            until it is measured on every scene (README, "Explored space and forbidden zones").
        explored_delta: that distance, m; None = a quarter of the body radius. The tip's own
            cross-section swept a tube of the body radius r around the path, all of it free;
            a body point within delta of the path leaves that tube by at most delta, so delta
            is the clearance the rule may give away; r / 4 gives away little while leaving
            constant-curvature modules room to follow a curved path (a smaller delta makes the
            rule infeasible, i.e. slacked, on every bend).
        swept_delta: how far (m) a body point may leave the space the body itself has swept
            while the controller holds it there (QPController.hold_to_swept: the retraction);
            None = an eighth of the body radius. The way in, reversed, keeps this distance 0;
            delta is room for the linearised rows and for a tip that comes back on the learned
            path rather than on its own, and the clearance the hold may give away (a generated
            scene's way in passes as close as 1 mm to an organ: r / 8 is 1 mm at r = 8 mm).
        explored_weight, forbidden_weight: penalties (linear and quadratic, per L0 of the rows)
            on the slacks of the explored-space rule and of the forbidden zones, dimensionless.
        safety_points: safety points per module (a count, evenly spaced, the tip included) where
            the explored-space rule and the forbidden zones are enforced.
        shape_weight: weight of the minimal-curvature task (sum of theta_m^2 / L_m, the bending
            energy of the arcs): with the tip fixed, it spreads a bend over every module instead
            of one, dimensionless; 0 (default) leaves it out.
        orientation_priority: where a commanded tip orientation sits (tasks.tip): "hard" (with the
            tip position, relaxed first when infeasible), "soft" (below it, weight
            orientation_weight), or "auto" (default): hard when at least two degrees of freedom
            remain for the body after the tip position, the trocar and the orientation rows.
        orientation_weight: weight of the orientation rows when soft or relaxed, per radian
            times L0, relative to the body tracking rows (dimensionless).
        turn_rate: largest rate at which the tip's frame turns toward a commanded direction or
            orientation, rad/s.
        polygon_sides: sides (a count) of the inscribed polygons that linearise the bending and
            tilt limits.
        solver: qpsolvers backend, a name ("daqp" default; "osqp", "quadprog", "piqp", "clarabel", ...).
        backup_solver: backends asked in turn when ``solver`` reports no solution, before the
            step falls back to relaxing anything (a name or a list of names; default quadprog, a
            dual active-set method, then clarabel, an interior-point one; None: none). An
            active-set solver can report a degenerate feasible problem infeasible (several rows
            through one vertex: a limit at its bound where the trocar's rows hold too; a module's
            base exactly at the port, where daqp and quadprog both failed and an LP and clarabel
            found the step); the fallback order is for problems that are infeasible, not for a
            backend's failure.
    Evaluation (``qp`` and ``pinv``):
        compiled: run the step's CasADi functions (kinematics, GMR, LQR, tasks and limits:
            flexopt.control.stepfunction) as generated C, cached on disk (~1 s to compile a new
            size once per machine); False: the same functions in CasADi's virtual machine
            (slower, no compiler needed). Both give the same steps up to rounding.
    Step bounds (every controller that handles limits): largest rates of the coordinates of q.
        pivot_rate: of the carrier's tilt components, rad/s.
        insertion_rate: of the insertion, m/s.
        bending_rate: of each module's bending components, rad/s (a bound on the command's step;
            not the plant's bending_rate, how fast a module's curvature follows its command).
        length_rate: of each module's length, m/s.
    """

    lam: float | None = None
    exact_counts: bool = False
    sample_std: float | None = None
    body_points: tuple[float, ...] | None = None
    nominal_elongation: float | None = None
    R: float = 0.1
    ds: float | None = None
    infinite_horizon: bool = False
    gain: float = 10.0
    tube_bound: float = 3.0
    tube_weight: float = 1e4
    trocar_weight: float = 1e4
    trocar_slip: float = 5e-4
    lateral_weight: float = 1.0
    length_weight: float = 1.0
    distance_weight: float = 1.0
    damping: float = 1e-3
    explored_rule: bool = False
    explored_delta: float | None = None
    swept_delta: float | None = None
    explored_weight: float = 1e4
    forbidden_weight: float = 1e4
    safety_points: int = 4
    shape_weight: float = 0.0
    orientation_priority: str = "auto"
    orientation_weight: float = 10.0
    turn_rate: float = 1.0
    polygon_sides: int = 16
    solver: str = "daqp"
    backup_solver: str | tuple[str, ...] | None = ("quadprog", "clarabel")
    compiled: bool = True
    pivot_rate: float = 1.0
    insertion_rate: float = 0.1
    bending_rate: float = 4.0
    length_rate: float = 0.1

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None, source: str = "controller") -> "ControllerSettings":
        """Validate a mapping of overrides; unknown keys and bad values raise ConfigError."""
        data = dict(data or {})
        names = {f.name: f for f in dataclasses.fields(cls)}
        values: dict[str, Any] = {}
        for key, value in data.items():
            if key not in names:
                raise unknown_key(source, shown_key(key), key, names)
            values[key] = _check(source, key, value)
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (``from_dict(to_dict())`` gives the same settings)."""
        d = dataclasses.asdict(self)
        for key in ("body_points", "backup_solver"):
            if isinstance(d[key], tuple):
                d[key] = list(d[key])
        return d

    def replace(self, **changes: Any) -> "ControllerSettings":
        """A copy with validated changes."""
        merged = self.to_dict()
        merged.update(changes)
        return ControllerSettings.from_dict(merged)


_POSITIVE = {"R", "gain", "orientation_weight", "turn_rate", "tube_weight", "trocar_weight", "trocar_slip", "explored_weight", "forbidden_weight", "pivot_rate", "insertion_rate",
             "bending_rate", "length_rate"}
_NONNEGATIVE = {"lateral_weight", "length_weight", "distance_weight", "damping", "shape_weight"}


def _check(source: str, key: str, value: Any) -> Any:
    if key in ("exact_counts", "infinite_horizon", "compiled", "explored_rule"):
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: {key} must be true or false, got {value!r}")
        return value
    if key == "backup_solver" and value is None:
        return None
    if key == "backup_solver" and isinstance(value, (list, tuple)):
        return tuple(_check(source, "backup_solver", name) for name in value)
    if key in ("solver", "backup_solver"):
        if not isinstance(value, str) or value not in SOLVERS:
            raise ConfigError(f"{source}: {key} must be one of {', '.join(SOLVERS)}, got {value!r}")
        return value
    if key == "orientation_priority":
        if value not in ("auto", "hard", "soft"):
            raise ConfigError(f"{source}: {key} must be auto, hard or soft, got {value!r}")
        return value
    if key == "polygon_sides":
        return integer(source, key, value, ge=4, le=256)
    if key == "safety_points":
        return integer(source, key, value, ge=1, le=64)
    if key == "body_points":
        if value is None:
            return None
        if not isinstance(value, (list, tuple)) or not value:
            raise ConfigError(f"{source}: {key} must be a non-empty list of body indices, got {value!r}")
        return tuple(real(source, f"{key}[{i}]", v, ge=0) for i, v in enumerate(value))
    if key in ("lam", "ds", "nominal_elongation", "sample_std", "explored_delta", "swept_delta"):
        if value is None:
            return None
        return real(source, key, value, ge=0 if key == "nominal_elongation" else None,
                    gt=None if key == "nominal_elongation" else 0)
    if key == "tube_bound":
        return real(source, key, value)
    if key in _POSITIVE:
        return real(source, key, value, gt=0)
    if key in _NONNEGATIVE:
        return real(source, key, value, ge=0)
    raise AssertionError(key)  # every field is handled above
