"""The prioritized body QP: stacked from blocks of named rows (inspectable, testable).

Variables x = [dq (n_dof), slacks of the slacked blocks (explored space, forbidden zones, tube,
the port's slip), slacks of the relaxed blocks (user limits), alpha (when the tip is scaled)];
:attr:`QPProblem.blocks` names them.

    minimise   sum over cost blocks w_k ||A_k dq - b_k||^2 / L0^2 + sum over slacked blocks w (sum t + sum t^2 / unit)
    subject to A_k dq = b_k                            equality blocks (the tip's: = alpha v dt when scaled)
               lb <= dq <= ub                          the bounds block
               G_k dq <= h_k                           inequality blocks (hard), relaxed blocks (+ t, t >= 0)
               G_k dq <= h_k + t,  t >= 0              slacked blocks (one t per row, or one shared)

Which task or limit gives which block, of which kind and weight, is decided before (the objects'
rows at the step, placed by :mod:`flexopt.control.priorities`: :mod:`flexopt.control.blocks`);
:func:`build_qp` only stacks the blocks by their kind, in their order. The least-squares cost is
divided by L0^2 (m^2) so that the Hessian is O(1) and the relative weights are dimensionless:
this keeps the problem well conditioned for every backend.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from .targets import BodyTargets

#: The kinds of block that build_qp stacks (the module docstring).
KINDS = ("equality", "bounds", "inequality", "relaxed", "slacked", "cost")


@dataclass
class Block:
    """Rows of one kind, from one task or limit (or one group of them, e.g. the user limits).

    name: its name in the QP's reports (QPProblem.eq_rows, g_rows, blocks); kind: one of KINDS.
    A, b: the rows (equality and cost: A dq = b / ~ b; inequality, relaxed, slacked: A dq <= b;
    bounds: lb = A, ub = b). weight: a cost's weight (None: rows weighted already), or a slack's
    linear weight (quadratic: weight / unit); shared: one slack for the block (its largest
    violation) instead of one per row; labels: the name of each row (G's, reports), the block's
    name by default; points: the point of each row (point limits, the tube); parts: named row
    ranges inside the block (g_rows, cost_blocks); scalable: the tip's rows, scaled by alpha
    (or tip_scale); over_tip: its slack costs more than scaling the tip (kept out of the 1e-6
    scaling of the tip-scaling stage)."""

    name: str
    kind: str
    A: np.ndarray
    b: np.ndarray
    weight: float | None = None
    unit: float = 1.0
    shared: bool = False
    labels: list[str] | None = None
    points: np.ndarray | None = None
    parts: dict[str, slice] | None = None
    scalable: bool = False
    over_tip: bool = False


@dataclass
class QPProblem:
    """min 1/2 x'Px + c'x s.t. Gx <= h, Ax = b, lb <= x <= ub; plus what the rows mean.

    blocks: slices of x by name ("dq", the slacks of the slacked and relaxed blocks, "alpha");
    eq_rows and g_rows: slices of the rows of A and G by name (the blocks', and their parts:
    "tip", "orientation", "trocar"; "tilt", "bending", "tube", "user", ...); g_names: the limit
    each row of G belongs to; cost_rows: the rows (A, b) in m of the cost block weighted already
    (the compiled soft level), cost_blocks: the rows of each soft task in them (by the names of
    priorities.SOFT); row_points: the point of each row of the blocks that have them (the
    tube's: its controlled points); hard_rows: the rows of G without a slack of their own (a
    leading block); targets: the body targets of the step."""

    P: np.ndarray
    c: np.ndarray
    G: np.ndarray
    h: np.ndarray
    A: np.ndarray
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    n_dq: int
    blocks: dict[str, slice]
    eq_rows: dict[str, slice]
    g_rows: dict[str, slice]
    g_names: list[str]
    cost_rows: tuple[np.ndarray, np.ndarray]
    hard_rows: slice = field(default_factory=lambda: slice(0, 0))
    row_points: dict[str, np.ndarray] = field(default_factory=dict)
    targets: BodyTargets | None = None
    cost_blocks: dict[str, slice] = field(default_factory=dict)
    #: [G; A] as one matrix, G and A its views (build_qp): what daqp takes, without a copy
    stacked: np.ndarray | None = field(default=None, repr=False)

    @property
    def alpha_index(self) -> int | None:
        """Index of alpha in x, or None when the tip is not scaled."""
        block = self.blocks.get("alpha")
        return None if block is None else block.start

    @property
    def user_names(self) -> list[str]:
        """The user limits' names, one per row of the "user" rows."""
        rows = self.g_rows.get("user")
        return [] if rows is None else list(self.g_names[rows])


def _extended(a: np.ndarray, size: int, fill: float) -> np.ndarray:
    """``a`` followed by ``fill`` up to ``size`` entries."""
    out = np.empty(size)
    out[:len(a)] = a
    out[len(a):] = fill
    return out


#: The group of each kind in build_qp: equalities, bounds, the hard rows of G (inequality and
#: relaxed blocks, in one order), the slacked rows, the cost.
_GROUP = {"equality": 0, "bounds": 1, "inequality": 2, "relaxed": 2, "slacked": 3, "cost": 4}


def build_qp(blocks: list[Block], *, length_unit: float, scale_tip: bool = False, tip_scale: float = 1.0,
             targets: BodyTargets | None = None) -> QPProblem:
    """Stack ``blocks`` (no solving) into the QP of the module docstring, each kind in the
    order given: ``length_unit`` L0 (m) divides the cost; ``scale_tip``: alpha in [0, 1] becomes
    a variable (J_tip dq = alpha v dt on the scalable block) and (1 - alpha)^2 dominates the rest
    of the cost, scaled by 1e-6 except the slacks of the over_tip blocks (the first stage of the
    lexicographic fallback); else the scalable block's b is scaled by ``tip_scale``. ConfigError
    for a block of an unknown kind, without a name, of a name another block has, or without rows
    (a block of parts excepted: its parts report their empty rows): the builder drops nothing."""
    groups: tuple[list[Block], ...] = ([], [], [], [], [])
    n_eq, seen = 0, set()
    for block in blocks:
        group = _GROUP.get(block.kind)
        if not block.name:
            raise ConfigError(f"a QP block of kind {block.kind!r} has no name: name every block")
        if group is None:
            raise ConfigError(f"QP block {block.name!r}: kind must be one of {', '.join(KINDS)}, got {block.kind!r}")
        if block.name in seen:
            raise ConfigError(f"two QP blocks are named {block.name!r}: give each block its own name")
        if not len(block.b) and block.parts is None:
            raise ConfigError(f"QP block {block.name!r} has no rows: leave it out of the blocks")
        seen.add(block.name)
        groups[group].append(block)
        if not group:
            n_eq += len(block.b)
    eq, bounds, hard, slacked, costs = groups
    if len(bounds) != 1:
        raise ConfigError(f"the QP needs one bounds block, got {len(bounds)}")
    lb, ub = bounds[0].A, bounds[0].b
    n = len(lb)
    unit2 = length_unit ** 2
    hess, cost_rows, cost_blocks = None, None, {}
    for block in costs:
        a, b = block.A, block.b
        if block.weight is None:  # (ndarray.dot: matmul's numbers, less overhead)
            a_t = a.T
            term = a_t.dot(a), a_t.dot(b)
            if cost_rows is None:  # (a copy: the caller's parts stay its own)
                cost_rows, cost_blocks = (a, b), dict(block.parts or {})
        else:
            w = block.weight
            term = w * a.T @ a, w * a.T @ b
        hess, grad = term if hess is None else (hess + term[0], grad + term[1])
    if hess is None:
        hess, grad = np.zeros((n, n)), np.zeros(n)
    # the rows of G: the hard rows (a leading block), then the slacked ones
    pieces, names, g_rows, row_points, n_g = [], [], {}, {}, 0
    for group in (hard, slacked):
        for block in group:
            k = len(block.b)
            rows_of = slice(n_g, n_g + k)
            pieces.append((block, rows_of))
            names += block.labels if block.labels is not None else [block.name] * k
            if block.parts is None:
                g_rows[block.name] = rows_of
            elif not n_g:  # the parts (the built-in limits within the hard rows), by name
                g_rows.update(block.parts)
            else:
                g_rows.update({name: slice(n_g + p.start, n_g + p.stop) for name, p in block.parts.items()})
            if block.points is not None:
                row_points[block.name] = block.points
            n_g += k
        if group is hard:
            n_hard = n_g
    h = (np.concatenate([block.b for block, _ in pieces]) if len(pieces) > 1 else pieces[0][0].b.copy() if pieces
         else np.zeros(0))
    # variables: dq, then the slacks (slacked blocks, then relaxed ones), then alpha
    columns, start, slacks = {"dq": slice(0, n)}, n, []
    for block, rows_of in pieces:
        if block.kind == "slacked":
            slacks.append((block, rows_of))
    for block, rows_of in pieces:
        if block.kind == "relaxed" and rows_of.stop > rows_of.start:
            slacks.append((block, rows_of))
    for block, rows_of in slacks:
        count = 1 if block.shared else rows_of.stop - rows_of.start
        columns[block.name] = slice(start, start + count)
        start += count
    if scale_tip:
        columns["alpha"] = slice(start, start + 1)
        start += 1
    n_x = start
    if n_x > n:  # room for the slacks and alpha, from 0, unbounded above (alpha's 1 is set below)
        P, c = np.zeros((n_x, n_x)), np.zeros(n_x)
        np.multiply(hess, 2.0 / unit2, out=P[:n, :n])
        np.multiply(grad, -2.0 / unit2, out=c[:n])
        lb, ub = _extended(lb, n_x, 0.0), _extended(ub, n_x, np.inf)
    else:
        P, c = np.multiply(hess, 2.0 / unit2), np.multiply(grad, -2.0 / unit2)
    # the inequality rows and then the equality rows are written into one matrix [G; A] (as the
    # solver takes them; G and A are views of it): one allocation, the slacks' columns included
    stacked = np.zeros((n_g + n_eq, n_x))
    for block, rows_of in pieces:
        stacked[rows_of, :block.A.shape[1]] = block.A
    G, a_eq = stacked[:n_g], stacked[n_g:]
    b_eq, eq_rows, row = np.empty(n_eq), {}, 0
    for block in eq:
        rows_of = eq_rows[block.name] = slice(row, row + len(block.b))
        a_eq[rows_of, :block.A.shape[1]] = block.A
        # (times 1.0 is the same number)
        b_eq[rows_of] = block.b if scale_tip or not block.scalable or tip_scale == 1.0 else tip_scale * block.b
        row = rows_of.stop
    for block, rows_of in slacks:
        column, w = columns[block.name], block.weight
        P.flat[column.start * (n_x + 1):column.stop * (n_x + 1):n_x + 1] = 2.0 * w / block.unit  # its diagonal
        c[column] = w
        # one slack per row, or one for the whole block (its largest violation)
        if column.stop - column.start > 1:
            G[np.arange(rows_of.start, rows_of.stop), np.arange(column.start, column.stop)] = -1.0
        else:
            G[rows_of, column.start] = -1.0
    if scale_tip:
        alpha = columns["alpha"].start
        for block in eq:
            if block.scalable:
                a_eq[eq_rows[block.name], alpha] = -block.b
                b_eq[eq_rows[block.name]] = 0.0
        # keeping a limit's rows costs more than scaling the tip: the slacks of the over_tip
        # blocks (the limits on places) are exempt from the 1e-6
        scaled = np.ones(n_x, bool)
        for block, _ in slacks:
            if block.over_tip:
                scaled[columns[block.name]] = False
        P[np.ix_(scaled, scaled)] *= 1e-6
        c[scaled] *= 1e-6
        P[alpha, alpha], c[alpha] = 2.0, -2.0
        ub[alpha] = 1.0
    if cost_rows is None:
        cost_rows = (np.zeros((0, n)), np.zeros(0))
    return QPProblem(P, c, G, h, a_eq, b_eq, lb, ub, n, columns, eq_rows, g_rows, names, cost_rows,
                     slice(0, n_hard), row_points, targets, cost_blocks, stacked)
