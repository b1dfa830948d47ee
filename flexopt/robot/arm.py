"""A rigid arm that carries the soft robot: a URDF arm through Pinocchio.

The arm holds a rigid shaft along the z axis of its flange frame; the first module starts at the
shaft's far end, ``shaft_length`` from the flange. Its joints are the carrier coordinates of q
(:class:`flexopt.robot.configuration.Layout`). The pip wheel of Pinocchio has no CasADi
bindings, so the arm is evaluated here, numerically, and enters the compiled soft-arm functions
as one input vector (:meth:`Arm.carrier_vector`): flange pose and 6 x n Jacobian, plus the height
and height Jacobian of the watched link points that must stay outside the patient.

Frames: everything is returned in the trocar frame (origin at the port, z into the patient); the
arm's base sits at ``base`` in it. Jacobians are Pinocchio's LOCAL_WORLD_ALIGNED ones: linear
velocity of the frame's origin and angular velocity, both in trocar-frame axes (m/rad, 1).
"""
from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .carrier import CarrierSpec

#: Joint origins at the end of the chain watched by the outside-the-patient rule, besides the
#: flange: the wrist (the last three joints), the part of the arm that comes near the port.
WATCHED_JOINTS = 3
#: The initial pose must be found to this residual (m, and rad on the shaft direction); the
#: search then goes on while the residual still decreases, down to round-off.
IK_TOLERANCE = 1e-10
IK_ITERATIONS = 300


def _rotation(rpy: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), the URDF convention (rad)."""
    import pinocchio as pin

    return np.asarray(pin.rpy.rpyToMatrix(*rpy))


@dataclass(slots=True)
class ArmFrames:
    """The arm at one q (trocar frame): flange rotation R (3, 3) and origin p (3,) m, its Jacobian
    J (6, n) (linear rows first), the watched points' heights z (k,) m (positive = inside the
    patient) and their Jacobians Jz (k, n); ``vector``: all of it packed as the compiled
    functions' carrier input (Arm.carrier_vector); ``insertion`` (Arm.insertion), m. (Not
    frozen: a frozen dataclass takes a microsecond more to build, and this is built at every
    control step.)"""

    R: np.ndarray
    p: np.ndarray
    J: np.ndarray
    z: np.ndarray
    Jz: np.ndarray
    vector: np.ndarray
    insertion: float


class Arm:
    """The Pinocchio model of a carrier arm, reduced to the joints that move its flange.

    Equal (and hashed) by its spec: the compiled functions of a layout are cached by it. One
    Arm serves every robot of its spec (:func:`load_arm`), in any thread: its Pinocchio data and
    last pose are guarded by a lock (uncontended, it costs a fraction of a microsecond)."""

    def __init__(self, spec: CarrierSpec, source: str = "<robot>"):
        import pinocchio as pin

        self.spec = spec
        try:
            urdf = spec.urdf
        except ConfigError as exc:  # the shipped URDFs are missing: say which file asked for them
            raise ConfigError(f"{source}: carrier.arm {spec.arm!r}: {exc}") from None
        try:
            full = pin.buildModelFromUrdf(str(urdf))
        except (RuntimeError, ValueError) as exc:
            raise ConfigError(f"{source}: carrier.arm {spec.arm!r}: cannot read the URDF {urdf} "
                              f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__}): give a "
                              f"readable URDF file") from None
        if not full.existFrame(spec.flange):
            frames = sorted({f.name for f in full.frames if f.name != "universe"})
            raise ConfigError(f"{source}: carrier.flange {spec.flange!r} is not a frame of the arm "
                              f"{spec.arm!r}; frames: {', '.join(frames)}")
        # lock every joint that does not move the flange (the panda's fingers): they are not
        # carrier coordinates
        chain = set(full.supports[full.frames[full.getFrameId(spec.flange)].parentJoint])
        locked = [j for j in range(1, full.njoints) if j not in chain]
        self.model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
        if self.model.nq != self.model.nv:
            raise ConfigError(f"{source}: carrier.arm {spec.arm!r}: only revolute and prismatic joints are "
                              "supported (a joint with nq != nv): give a URDF or a carrier.flange whose "
                              "chain has no other")
        self.n_joints: int = self.model.nq
        self.joint_names: tuple[str, ...] = tuple(self.model.names[1:])
        self.flange_id = self.model.getFrameId(spec.flange)
        self.watched_joints = tuple(range(max(1, self.model.njoints - WATCHED_JOINTS), self.model.njoints))
        #: Position limits (rad or m) and velocity limits (rad/s or m/s) of the URDF.
        self.lower = np.asarray(self.model.lowerPositionLimit, float).copy()
        self.upper = np.asarray(self.model.upperPositionLimit, float).copy()
        self.velocity = np.asarray(self.model.velocityLimit, float).copy()
        #: The share of ``velocity`` the controller may use and how far inside ``lower``/``upper``
        #: it keeps the joints (carrier.velocity_margin, carrier.position_margin of the model file).
        self.velocity_margin: float = spec.velocity_margin
        self.position_margin: float = spec.position_margin
        narrowest = int(np.argmin(self.upper - self.lower))
        if 2 * spec.position_margin >= self.upper[narrowest] - self.lower[narrowest]:
            raise ConfigError(f"{source}: carrier.position_margin {spec.position_margin:g} leaves no range to "
                              f"{self.joint_names[narrowest]} (limits [{self.lower[narrowest]:g}, "
                              f"{self.upper[narrowest]:g}]): give less than half its range")
        #: The limits the controller holds as hard step bounds (rad or m, rad/s or m/s): the URDF's
        #: position limits narrowed by position_margin, velocity_margin of its velocity limits.
        self.held_lower = self.lower + spec.position_margin
        self.held_upper = self.upper - spec.position_margin
        self.held_velocity = spec.velocity_margin * self.velocity
        if spec.home is not None and len(spec.home) != self.n_joints:
            raise ConfigError(f"{source}: carrier.home must have {self.n_joints} joint angles (the joints of "
                              f"{spec.arm!r} up to {spec.flange}), got {len(spec.home)}")
        self.base_rotation = _rotation(np.asarray(spec.base_rotation))
        self.base_position = np.asarray(spec.base_position, float)
        # the base placed in the model itself (the joints and frames hung on the URDF's root):
        # Pinocchio's world is then the trocar frame, and no pose or Jacobian needs turning
        base = pin.SE3(self.base_rotation, self.base_position)
        for j in range(1, self.model.njoints):
            if self.model.parents[j] == 0:
                self.model.jointPlacements[j] = base * self.model.jointPlacements[j]
        for frame in self.model.frames:
            if frame.parentJoint == 0 and frame.name != "universe":
                frame.placement = base * frame.placement
        self.data = self.model.createData()
        self.shaft_length: float = spec.shaft_length
        self._last: tuple[bytes, ArmFrames] | None = None
        self._lock = threading.Lock()

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Arm) and other.spec == self.spec

    def __hash__(self) -> int:
        return hash(self.spec)

    def __repr__(self) -> str:
        return f"Arm({self.spec.arm!r}, flange={self.spec.flange!r}, joints={self.n_joints})"

    @property
    def base(self) -> np.ndarray:
        """(4, 4) homogeneous transform of the arm's base in the trocar frame."""
        out = np.eye(4)
        out[:3, :3], out[:3, 3] = self.base_rotation, self.base_position
        return out

    @property
    def n_watched(self) -> int:
        """Number of watched points (the wrist's joint origins and the flange)."""
        return len(self.watched_joints) + 1

    @property
    def carrier_size(self) -> int:
        """Length of :meth:`carrier_vector`."""
        return 12 + 6 * self.n_joints + self.n_watched * (1 + self.n_joints)

    def frames(self, q_arm: np.ndarray) -> ArmFrames:
        """The arm at joint values q_arm (n,), rad: one Pinocchio pass (about 20 us from Python,
        most of it reading the poses), the last one kept, since a step asks for the same q
        several times (so the arrays are shared: do not modify them)."""
        key = q_arm.tobytes()
        last = self._last
        if last is not None and last[0] == key:
            return last[1]
        with self._lock:
            return self._frames(key, q_arm)

    def _frames(self, key: bytes, q_arm: np.ndarray) -> ArmFrames:
        import pinocchio as pin

        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, np.ascontiguousarray(q_arm, float))
        place = pin.updateFramePlacement(model, data, self.flange_id)
        J = pin.getFrameJacobian(model, data, self.flange_id, pin.LOCAL_WORLD_ALIGNED)
        p = place.translation
        n_w = len(self.watched_joints)
        # Jz column-major, as the vector packs it (its ravel is then a view)
        z, Jz = np.empty(n_w + 1), np.empty((n_w + 1, self.n_joints), order="F")
        placements, world = data.oMi, pin.LOCAL_WORLD_ALIGNED
        for i, j in enumerate(self.watched_joints):  # only the height (the trocar frame's z) matters
            z[i] = placements[j].translation[2]
            Jz[i] = pin.getJointJacobian(model, data, j, world)[2]
        z[n_w], Jz[n_w] = p[2], J[2]
        rot = place.rotation
        vector = np.concatenate([rot.ravel(order="F"), p, J.ravel(order="F"), z, Jz.ravel(order="F")])
        out = ArmFrames(rot, p, J, z, Jz, vector, float(p.dot(rot[:, 2])) + self.shaft_length)
        self._last = (key, out)
        return out

    def skeleton(self, q_arm: np.ndarray) -> np.ndarray:
        """(n + 3, 3) points (m) of the arm drawn as a skeleton: the base, every joint origin, the
        flange and the end of the shaft (the base of module 1)."""
        import pinocchio as pin

        with self._lock:
            pin.forwardKinematics(self.model, self.data, np.ascontiguousarray(q_arm, float))
            place = pin.updateFramePlacement(self.model, self.data, self.flange_id)
            points = [self.base_position] + [self.data.oMi[j].translation for j in range(1, self.model.njoints)]
            points += [place.translation, place.translation + self.shaft_length * place.rotation[:, 2]]
            return np.array(points)

    def carrier_vector(self, q_arm: np.ndarray) -> np.ndarray:
        """The arm's input of the compiled functions (:func:`flexopt.robot.pcc.unpack_carrier`
        reads it): [R (9, column-major), p (3), J (6 n, column-major), z (k), Jz (k n, column-major)]
        (shared with the frames of q_arm: do not modify it)."""
        return self.frames(q_arm).vector

    def insertion(self, q_arm: np.ndarray) -> float:
        """Signed position of the base of module 1 along the shaft from the trocar's plane of the
        shaft, (p_flange + shaft_length z) . z, m: the ideal carrier's ``insertion`` (negative
        while the base is outside)."""
        return self.frames(q_arm).insertion

    def rcm_error(self, q_arm: np.ndarray) -> float:
        """Distance (m) of the trocar point from the shaft's line."""
        f = self.frames(q_arm)
        z = f.R[:, 2]
        return float(np.linalg.norm(f.p - (f.p @ z) * z))

    def initial_joints(self, base_distance: float, source: str = "<robot>") -> np.ndarray:
        """Joint values that put the shaft on the trocar axis (z) with the base of module 1 at
        -``base_distance`` on it (m): the pose of the paper's start (body outside, tip at the port).
        Damped least squares from ``home`` within the held joint limits (held_lower, held_upper:
        the controller must be able to keep the start); ConfigError naming ``source`` and the arm
        when it does not reach the pose."""
        target = np.array([0.0, 0.0, -(base_distance + self.shaft_length)])
        lower, upper = self.held_lower, self.held_upper
        inner = lower + 1e-3 * (upper - lower), upper - 1e-3 * (upper - lower)
        q = (np.asarray(self.spec.home, float) if self.spec.home is not None
             else 0.5 * (self.lower + self.upper))
        q = np.clip(q, *inner)
        best, err = q, np.inf
        for _ in range(IK_ITERATIONS):
            f = self.frames(q)
            z = f.R[:, 2]
            # position of the flange and the shaft direction: z x e_z is the rotation that turns
            # the shaft onto the axis (its components normal to z; about z the pose is free)
            normals = f.R[:, :2]
            residual = np.concatenate([target - f.p, normals.T @ np.cross(z, [0.0, 0.0, 1.0])])
            now = float(np.linalg.norm(residual))
            if now < err:
                best, err = q, now
            elif err < IK_TOLERANCE:  # converged to round-off: the start is exact to ~1e-16 m
                break
            jac = np.vstack([f.J[:3], normals.T @ f.J[3:]])
            damping = 1e-12 + min(now, 1.0) * 1e-2
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(5), residual)
            q = np.clip(q + step, *inner)
        q = best
        outside = self.frames(q).z
        if err >= IK_TOLERANCE:
            raise ConfigError(f"{source}: carrier arm {self.spec.arm!r} cannot reach the port: no pose within its "
                              f"joint limits puts the shaft on the trocar axis with the flange at "
                              f"{target.tolist()} m (closest: {err * 1e3:.1f} mm off); move carrier.base, or change "
                              f"carrier.home or carrier.shaft_length")
        if outside.max() > 0:
            raise ConfigError(f"{source}: carrier arm {self.spec.arm!r}: at the initial pose a link point is "
                              f"{outside.max() * 1e3:.1f} mm inside the patient (z > 0); move carrier.base")
        return q


_ARMS: dict[CarrierSpec, Arm] = {}


def load_arm(spec: CarrierSpec, source: str = "<robot>") -> Arm:
    """The arm of ``spec``, built once per process (~1 ms; a Robot and its spec's check share it);
    ConfigError naming ``source`` when the URDF or the flange is wrong."""
    arm = _ARMS.get(spec)
    if arm is None:
        arm = _ARMS[spec] = Arm(spec, source)
    return arm
