"""The priorities of the body QP as data: what is hard, what is soft and with which weight, and
what gives way, in which order, when the hard level is infeasible.

Read top to bottom, this is the controller (paper §5.1, its body control solved as one QP):

- HARD: the tip task (the surgeon's command, exact), the tip's orientation when one is
  commanded and the setting orientation_priority makes it hard (ORIENTATION), the trocar (the body at the port stays on
  it; on an arm, while no soft body crosses the port, the shaft's line through the port), the
  step bounds (box and rates of every coordinate: an arm's URDF position and velocity limits),
  the tilt and bending polygons (on an actuated model the chambers' strain ranges, exact rows, in
  place of the bending polygons), the arm's links outside the patient, every user limit, and, each
  row with a penalised slack (SLACKED: exact whenever the rows can be kept, the least violation
  otherwise), the explored-space rule, the forbidden zones, the learned tube and, with the trocar,
  the port point's slide along the body (limits.slip: a bound that a bent outside body cannot
  always keep within the rates; hard, at a bound of 0.1 mm, it relaxed the whole trocar at 55
  steps of obstacle-cutting, where its least violation keeps the port's normal rows exact).
- SOFT: least squares in the null space of the hard level, weights named by the settings they
  come from (a number is a fixed weight). Rows are in metres; the QP divides them by L0^2. On an
  arm, the shaft's line through the port while the soft body crosses it (the remote centre).
- FALLBACK: the attempts in order; the first that the solver answers is the step. Each names
  what it relaxes to a heavy penalty (RELAXED_WEIGHT), and whether the tip command is scaled
  (J_tip dq = alpha v dt, the largest feasible alpha in [0, 1]: a two-stage lexicographic QP that
  keeps the direction of the surgeon's command). The orientation gives way first: the surgeon
  commands the tip's position. A planned command (the retraction's, not the surgeon's) is slowed,
  and then its user limits (the retraction's own) relaxed, before the trocar is: the port is
  never torn to keep to a schedule or a shape. An attempt that
  relaxes nothing present in the step (no body at the port, no user limit, no hard orientation)
  is the problem before it, and is skipped. An attempt answered with a slack on a forbidden
  zone is solved again with the tip scaled, its status then ``tip_scaled`` with ZONE_BLOCKED: a
  zone outranks the surgeon's command. If none is answered, the controller steps back
  inside the limits and reports ``solver_failed``.
"""
from __future__ import annotations

from dataclasses import dataclass

#: Hard equalities (tasks met exactly), by name.
HARD_EQUALITIES = ("tip", "trocar")
#: The tip orientation tasks (tasks.tip), one per kind of command: "direction" (2 rows, the
#: tangent) or "orientation" (3 rows, the whole frame). Hard with the tip, or soft with the weight
#: orientation_weight (rows in rad, times L0 in the cost), as the setting orientation_priority says.
ORIENTATION = ("direction", "orientation")
#: The hard limits whose rows have no slack, by name: the bounds (a block of their own), the
#: built-in limits stacked as the place "hard", and the user limits. The hard limits with a
#: slack are SLACKED; a built-in limit is in one of the two.
HARD_LIMITS = ("bounds", "tilt", "bending", "chambers", "outside", "user")
#: Hard rows with a slack, and the setting that weighs the slack (linear and quadratic), in the
#: order the QP stacks them (last in G). The point limits' rows are in m, weighed per L0.
SLACKED = {"explored": "explored_weight", "forbidden": "forbidden_weight", "tube": "tube_weight",
           "trocar_slip": "trocar_weight"}
#: When a step has a slack on a point limit, the controller makes those slacks least before it
#: minimises the cost (fallback.least_slack), block by block in this order, approximately:
#: each block's slack weighs LEAST_SLACK_RATIO times the next one's (per L0 of the rows). A zone
#: told by a surgeon or a sensor comes first, then the port point's slide along the body (a slacked
#: explored rule, ranked above it, slid it 0.59 mm against a bound of 0.5), then where the tip or
#: the body has been. The
#: learned tube keeps its penalty alone (its slack is exact on tests/test_controllers.py's cases;
#: held there too, it would change every insertion measured so far, not only the point limits').
LEAST_SLACK_ORDER = ("forbidden", "trocar_slip", "explored")
LEAST_SLACK_RATIO = 1e4
#: Slacked blocks whose rows share one slack: the least largest violation, spread over the body,
#: rather than the least sum (which lets a few points take it all: a body too short for the
#: explored path then cut one corner deep instead of every point a little).
SHARED_SLACK = ("explored",)
#: Weight of an arm's remote centre of motion while the soft body crosses the port (tasks.rcm):
#: the shaft's line kept on the port 30x tighter (in m) than a body point on its target.
RCM_WEIGHT = 1e3
#: Soft tasks and their weights (a setting's name, or a number), in the order they are stacked.
SOFT = (("body", 1.0), ("follow_the_leader", "lateral_weight"), ("lengths", "length_weight"),
        ("damping", "damping"), ("tip_distance", "distance_weight"), ("shape", "shape_weight"),
        ("rcm", RCM_WEIGHT))
#: Weight of what an attempt relaxes: a setting's name, or a number (user limits: per unit of
#: their rows measured in L0, linear and quadratic; a hard user task: of its rows in m).
RELAXED_WEIGHT = {"trocar": "trocar_weight", "user": 1e6, "orientation": "orientation_weight"}

#: The kind of each block of the QP at the hard level (qp.Block, qp.KINDS), by the name of its
#: place: the built-in tasks and limits, "hard" the built-in hard limits' rows (HARD_LIMITS but
#: the bounds and the user limits, stacked in the step function), "soft" the built-in soft
#: tasks' rows (SOFT, stacked with their weights), "user" the user limits' rows, "task" a user
#: task of priority "soft", "hard_task" one of priority "hard".
KIND = {"tip": "equality", "direction": "equality", "orientation": "equality", "trocar": "equality",
        "hard_task": "equality", "bounds": "bounds", "hard": "inequality", "user": "inequality",
        **{name: "slacked" for name in SLACKED}, "soft": "cost", "task": "cost"}
#: What an attempt makes of what it relaxes (Attempt.relax): the trocar and the orientation become
#: costs (RELAXED_WEIGHT), the user limits hard rows with a slack each ("relaxed"), the hard
#: user tasks costs (RELAXED_WEIGHT["user"]). The places relaxed with each name of Attempt.relax:
RELAXES = {"trocar": ("trocar",), "orientation": ("direction", "orientation"), "user": ("user", "hard_task")}
RELAXED_KIND = {"trocar": "cost", "direction": "cost", "orientation": "cost", "user": "relaxed", "hard_task": "cost"}
#: Places in force only with another one at its hard level: the port point's slip with the trocar.
WITH = {"trocar_slip": "trocar"}
#: The order in which the QP stacks the blocks of each kind (by place; the bounds: one block). The
#: hard and the relaxed rows share one order: the relaxed rows stay among the hard rows of G.
STACK_ORDER = {"equality": ("tip", "direction", "orientation", "trocar", "hard_task"),
               "inequality": ("hard", "user"), "relaxed": ("hard", "user"), "slacked": tuple(SLACKED),
               "cost": ("soft", "trocar", "task", "hard_task", "direction", "orientation")}
#: Slacked places whose rows are dimensionless (Mahalanobis distances): their slack weighs per
#: unit; the others' rows are in m and their slack weighs per L0.
DIMENSIONLESS = ("tube",)
#: Places whose slack costs more than scaling the tip (the limits on places: a user's, the
#: explored space, the forbidden zones, the port): exempt from the 1e-6 of the tip-scaling stage
#: (a micrometre of it already outweighs the whole of alpha's term; a weight 1e6 times more made
#: P's diagonal 1e15 and every backend failed on problems an LP finds feasible).
OVER_TIP = ("user", "explored", "forbidden", "trocar_slip")


@dataclass(frozen=True)
class Attempt:
    """One try at the step: its status if it succeeds, what it relaxes, whether it scales the tip."""

    status: str
    relax: tuple[str, ...] = ()
    scale_tip: bool = False
    #: Tried for planned commands only (Controller.step(..., planned=True)).
    planned_only: bool = False


FALLBACK = (
    Attempt("optimal"),
    Attempt("orientation_relaxed", relax=("orientation",)),
    Attempt("tip_scaled", relax=("orientation",), scale_tip=True, planned_only=True),
    Attempt("limits_relaxed", relax=("orientation", "user"), scale_tip=True, planned_only=True),
    Attempt("trocar_relaxed", relax=("orientation", "trocar")),
    Attempt("tip_scaled", relax=("orientation", "trocar"), scale_tip=True),
    Attempt("limits_relaxed", relax=("orientation", "trocar", "user"), scale_tip=True),
)


def weight_value(weight: str | float, settings) -> float:
    """A weight of this table as a number: a setting's value, or the number itself."""
    return float(getattr(settings, weight)) if isinstance(weight, str) else float(weight)


def orientation_hard(settings, n_dof: int, turn) -> bool:
    """Whether the rows of an orientation command ``turn`` (orientation.TipTurn, or None) are hard:
    settings.orientation_priority; "auto": when two degrees of freedom or more remain after the
    tip (3), the trocar (2) and these rows."""
    if turn is None:
        return False
    if settings.orientation_priority == "auto":
        return n_dof - 3 - 2 - turn.n_rows >= 2
    return settings.orientation_priority == "hard"


#: The reason a step's status gives when the tip command was stopped at a forbidden zone's
#: boundary (limits.points.stop_at_boundary).
ZONE_BLOCKED = "zone_blocked"


#: What joins the reasons of one step's status ("tip_scaled+zone_blocked").
REASON_SEPARATOR = "+"


def join_status(status: str, reason: str) -> str:
    """A step's status with one more ``reason``, after the fallback's attempt, joined by
    REASON_SEPARATOR ("tip_scaled+zone_blocked"); "optimal" is never joined: it gives way to
    the reason, and a reason the status already gives is not repeated."""
    if status == "optimal":
        return reason
    return status if reason in status.split(REASON_SEPARATOR) else f"{status}{REASON_SEPARATOR}{reason}"
