"""How a module is actuated: its chambers (or tendons) and the exact map between the module's
configuration and their lengths (the ``actuation:`` block of a model file).

A module of backbone length L bent by the bending vector (theta_x, theta_y) (:mod:`flexopt.robot.pcc`:
it bends toward the direction (cos phi, sin phi) of its base frame, theta = |(theta_x, theta_y)|)
carries n actuators evenly spaced at the distance d (``offset``) from its axis, the i-th at the angle
phi_i = phase + 2 pi i / n. Under constant curvature each actuator is an arc parallel to the backbone
(Webster & Jones 2010, the configuration-to-actuator map):

    l_i = L - d theta cos(phi - phi_i) = L - d (theta_x cos phi_i + theta_y sin phi_i),

linear in (theta_x, theta_y, L): l = A [theta_x, theta_y, L]. The actuator on the inside of the bend
is the shortest. For n >= 3 evenly spaced actuators sum_i cos phi_i = sum_i sin phi_i = 0 and
sum_i cos^2 phi_i = n / 2, so the map has the closed-form inverse

    L = mean_i l_i,   (theta_x, theta_y) = -(2 / (n d)) sum_i (l_i - L) (cos phi_i, sin phi_i),

and two sign-free identities hold whatever the phase: mean_i l_i = L and
sqrt(2/n sum_i (l_i - L)^2) = d theta.

A pneumatic chamber only lengthens: its strain l_i / L0 - 1 lies in ``strain`` = [lo, hi] (0 and the
module's elongation for the STIFF-FLOP module), so a module at rest length or at full length cannot
bend and the largest bend, d theta <= (hi - lo) L0 / 2 in the worst direction, is at mid range. A
tendon only pulls; its backbone keeps (nearly) its length and its strain range is that of the
tendon's path, lo < 0 < hi. Units: m, rad, Pa, N.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Mapping

import casadi as ca
import numpy as np

from ..errors import ConfigError
from ..validation import check_keys, integer, real

#: Kinds of actuation.
TYPES = ("pneumatic", "tendon")
#: The force limit's key of each kind: chamber pressures (Pa) or tendon tensions (N).
FORCE_KEY = {"pneumatic": "pressure", "tendon": "tension"}


@dataclass(frozen=True)
class ActuationSpec:
    """The ``actuation:`` block of a model file (SI units).

    type: "pneumatic" (chambers that push) or "tendon" (tendons that pull).
    chambers: n >= 3 actuators per module, evenly spaced.
    offset: d, distance of each actuator's axis from the module's axis, m (0 < d < radius).
    phase: angle of the first actuator in the module's base frame, rad (measured from its x axis).
    strain: (lo, hi): each actuator's length lies in [(1 + lo) L0, (1 + hi) L0].
    max_force: the largest gauge pressure of a chamber, Pa (``pressure.max``), or the largest
        tension of a tendon, N (``tension.max``).
    youngs_modulus: E of the body, Pa: the controller's model of its stiffness under load.
    density: rho of the body, kg/m^3: the controller's model of its weight.
    """

    type: str
    chambers: int
    offset: float
    phase: float
    strain: tuple[float, float]
    max_force: float
    youngs_modulus: float = 1e6
    density: float = 1100.0

    @classmethod
    def from_dict(cls, data: Any, source: str, radius: float) -> "ActuationSpec":
        """Validate the block of a model file whose body radius is ``radius`` (m); a bad value
        raises a one-line ConfigError naming ``source`` and the key (``actuation.offset``)."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source}: actuation must be a mapping (type, chambers, offset, ...), got {data!r}")
        kind = data.get("type")
        if kind not in TYPES:
            raise ConfigError(f"{source}: actuation.type must be one of {', '.join(TYPES)}, got {kind!r}")
        force = FORCE_KEY[kind]
        where = f"{source}: actuation"
        check_keys(where, data, ("type", "chambers", "offset", "strain", force),
                   ("phase", "youngs_modulus", "density"))
        chambers = integer(source, "actuation.chambers", data["chambers"], ge=3)
        offset = real(source, "actuation.offset", data["offset"], gt=0)
        if offset >= radius:
            raise ConfigError(f"{where}.offset {offset:g} m must be less than the body's radius {radius:g} m "
                              f"(the actuators lie inside the body)")
        strain = data["strain"]
        if not isinstance(strain, (list, tuple)) or len(strain) != 2:
            raise ConfigError(f"{where}.strain must be a list [lo, hi] of the actuators' strains, got {strain!r}")
        lo = real(source, "actuation.strain[0]", strain[0], gt=-1)
        hi = real(source, "actuation.strain[1]", strain[1])
        if hi <= lo:
            raise ConfigError(f"{where}.strain [{lo:g}, {hi:g}] is empty: give lo < hi")
        limit = data[force]
        if not isinstance(limit, Mapping):
            raise ConfigError(f"{where}.{force} must be a mapping {{max: ...}}, got {limit!r}")
        check_keys(f"{where}.{force}", limit, ("max",), ())
        return cls(type=kind, chambers=chambers, offset=offset,
                   phase=real(source, "actuation.phase", data.get("phase", 0.0)), strain=(lo, hi),
                   max_force=real(source, f"actuation.{force}.max", limit["max"], gt=0),
                   youngs_modulus=real(source, "actuation.youngs_modulus", data.get("youngs_modulus", 1e6), gt=0),
                   density=real(source, "actuation.density", data.get("density", 1100.0), gt=0))

    def to_dict(self) -> dict[str, Any]:
        """The block as a model file writes it (``from_dict(to_dict())`` is the identity)."""
        return {"type": self.type, "chambers": self.chambers, "offset": self.offset, "phase": self.phase,
                "strain": list(self.strain), FORCE_KEY[self.type]: {"max": self.max_force},
                "youngs_modulus": self.youngs_modulus, "density": self.density}

    @property
    def angles(self) -> np.ndarray:
        """(n,) phi_i = phase + 2 pi i / n, rad: each actuator's angle in the module's base frame."""
        return self.phase + 2 * math.pi * np.arange(self.chambers) / self.chambers

    @cached_property
    def length_matrix(self) -> np.ndarray:
        """(n, 3) A of l = A [theta_x, theta_y, L] (m): one module's actuator lengths (read-only:
        made once, the limit checks read it at every step)."""
        phi = self.angles
        out = np.column_stack([-self.offset * np.cos(phi), -self.offset * np.sin(phi), np.ones(self.chambers)])
        out.setflags(write=False)
        return out

    @cached_property
    def _bending_map(self) -> np.ndarray:
        """(2, n) the bending columns of :attr:`length_matrix`, transposed, contiguous."""
        return np.ascontiguousarray(self.length_matrix[:, :2].T)

    @property
    def inverse_matrix(self) -> np.ndarray:
        """(3, n) the closed-form inverse of :attr:`length_matrix`: [theta_x, theta_y, L] = B l."""
        phi, n = self.angles, self.chambers
        return np.vstack([-2 / (n * self.offset) * np.cos(phi), -2 / (n * self.offset) * np.sin(phi),
                          np.full(n, 1.0 / n)])

    def length_range(self, rest_length: float) -> tuple[float, float]:
        """((1 + lo) L0, (1 + hi) L0): the shortest and longest actuator of a module whose rest
        length is ``rest_length`` (m)."""
        lo, hi = self.strain
        return (1 + lo) * rest_length, (1 + hi) * rest_length

    def largest_bend(self, rest_length: float, length: float) -> float:
        """The largest bending angle (rad) a module of backbone length ``length`` (m) reaches in
        every direction with each actuator within its strain range: d theta <= min(L - (1 + lo) L0,
        (1 + hi) L0 - L) (the worst direction has an actuator on the bend's plane); 0 outside the
        range."""
        lo, hi = self.strain
        room = min(length - (1 + lo) * rest_length, (1 + hi) * rest_length - length)
        return max(room, 0.0) / self.offset


def actuator_lengths(spec: ActuationSpec, bending: Any, lengths: Any) -> Any:
    """The actuators' lengths (M, n) m of modules with bending vectors ``bending`` (M, 2) rad and
    backbone lengths ``lengths`` (M,) m: l_mi = L_m - d (theta_x cos phi_i + theta_y sin phi_i).
    numpy arrays give a numpy array; CasADi matrices (SX or MX) a CasADi matrix of the same shape."""
    if isinstance(bending, (ca.SX, ca.MX, ca.DM)) or isinstance(lengths, (ca.SX, ca.MX, ca.DM)):
        return ca.mtimes(bending, ca.DM(spec._bending_map)) + ca.repmat(lengths, 1, spec.chambers)
    bending, lengths = np.asarray(bending, float), np.asarray(lengths, float)
    return bending @ spec._bending_map + lengths[..., None]


def configuration_of(spec: ActuationSpec, actuators: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inverse map: (bending vectors (..., 2) rad, backbone lengths (...,) m) of actuator
    lengths (..., n) m."""
    out = np.asarray(actuators, float) @ spec.inverse_matrix.T
    return out[..., :2], out[..., 2]


def strain_excess(spec: ActuationSpec, rest_length: float, bending: np.ndarray, lengths: np.ndarray) -> float:
    """The largest strain by which an actuator of modules (``bending`` (M, 2) rad, ``lengths``
    (M,) m, rest length ``rest_length`` m) lies outside ``spec.strain``: > 0 outside, <= 0 inside."""
    shortest, longest = spec.length_range(rest_length)
    actuators = bending @ spec._bending_map + lengths[:, None]  # actuator_lengths of numbers
    return max(shortest - float(actuators.min()), float(actuators.max()) - longest) / rest_length


def bend_within_range(spec: ActuationSpec, rest_length: float, bending: np.ndarray,
                      lengths: np.ndarray) -> np.ndarray:
    """The bending vectors (M, 2) rad shrunk radially, each module at its length ``lengths`` (M,)
    m (within ``spec.length_range``), by the least factor that puts every actuator in its range:
    the largest s in [0, 1] with (1 + lo) L0 <= L + s c_i <= (1 + hi) L0, c_i = l_i - L, a closed
    form (the bending circle's radial shrink, for the chamber polytope at the module's length),
    less a few units of rounding, so that the result is inside. Modules already inside are kept."""
    shortest, longest = spec.length_range(rest_length)
    actuators = bending @ spec._bending_map + lengths[:, None]  # actuator_lengths of numbers
    if actuators.min() >= shortest and actuators.max() <= longest:
        return bending
    out = ((actuators > longest) | (actuators < shortest)).any(axis=1)  # the others stay as they are
    offsets = actuators[out] - lengths[out, None]  # c_mi = l_mi - L_m
    room = np.where(offsets > 0, longest - lengths[out, None], lengths[out, None] - shortest)
    room = np.maximum(room - 8 * np.finfo(float).eps * longest, 0.0)  # inside, not on the edge by rounding
    need = np.abs(offsets)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(need > room, room / need, 1.0)
    bending = bending.copy()
    bending[out] *= np.clip(ratio.min(axis=1), 0.0, 1.0)[:, None]
    return bending
