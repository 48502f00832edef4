r"""One robot description read by both engines: Pinocchio for control, MuJoCo for simulation.

:class:`RobotModel` loads a single MJCF (or URDF) file with
``pinocchio.buildModelFromMJCF`` / ``buildModelFromUrdf`` and
``mujoco.MjModel.from_xml_path`` and checks at load time, instead of assuming, that the
two engines read the same robot: the same joints in the same order, one configuration
variable per degree of freedom (``nq == nv``), the same joint limits, armatures and
gravity, and the same placement of every named body and site at two configurations
(this catches pin 4.1.0's MJCF loader ignoring ``pos`` / ``quat`` of the top-level body).
:meth:`RobotModel.from_pinocchio` and :meth:`RobotModel.from_mujoco` wrap models already
built (a pink or mink user's) with the same checks; a Pinocchio model alone makes a robot
without its MuJoCo half (kinematics and dynamics only).

Kinematic quantities come from Pinocchio and are cached per configuration: the first
call with a new ``q`` runs ``computeJointJacobians`` and ``updateFramePlacements``
once, and every later call with the same ``q`` bytes (any frame) reuses them. Dynamics
(``crba``, ``rnea``) and the Jacobian drift work on their own ``pinocchio.Data`` so that
they never invalidate that cache. The ``mj_*`` methods are the MuJoCo mirror used by the
tests.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from importlib.resources import as_file, files
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from contopt._validate import FloatArray, as_vector
from contopt.exceptions import InputError

_REFERENCES = {
    "local_world_aligned": pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
    "world": pin.ReferenceFrame.WORLD,
    "local": pin.ReferenceFrame.LOCAL,
}
# Frame types tried in this order when several pinocchio frames share a name.
_FRAME_PREFERENCE = (
    pin.FrameType.OP_FRAME,
    pin.FrameType.BODY,
    pin.FrameType.JOINT,
    pin.FrameType.FIXED_JOINT,
    pin.FrameType.SENSOR,
)
_PLACEMENT_TOL = 1e-6  # [m] load-time agreement of body / site placements


@dataclass(frozen=True)
class Capsule:
    """A collision capsule rigidly attached to a robot frame.

    Parameters
    ----------
    frame : str
        Name of the pinocchio frame (a body) carrying the capsule.
    a, b : ndarray, shape (3,)
        End points of the capsule's axis segment in that frame [m] (``a == b`` for a
        sphere).
    radius : float
        Radius [m].
    name : str
        Label (the MuJoCo geom name when read from the model).
    """

    frame: str
    a: FloatArray
    b: FloatArray
    radius: float
    name: str = ""


class RobotModel:
    """A fixed-base robot with revolute / prismatic joints, in Pinocchio and MuJoCo.

    Build it with :meth:`from_mjcf`, :meth:`from_urdf`, :meth:`pa10` or :meth:`puma560`
    (or by name with :func:`contopt.robot.load_robot`), or wrap models already built
    with :meth:`from_pinocchio` (a ``pinocchio.Model``, optionally with its
    ``mujoco.MjModel``) and :meth:`from_mujoco` (an ``MjModel`` with its
    ``pinocchio.Model``). All methods take numpy arrays and return new numpy arrays;
    ``n`` is the number of joints (``nq == nv == n``, checked at load).

    Attributes
    ----------
    path : Path or None
        The file both engines read (None for a wrapped model).
    source : str
        What the robot was built from, as the errors name it (``"model file ..."``,
        ``"pinocchio model 'panda'"``, ``"mj_model"``).
    pin_model : pinocchio.Model
    mj_model : mujoco.MjModel
        (an :class:`~contopt.exceptions.InputError` when wrapped from a Pinocchio model
        alone: see :attr:`has_mujoco`)
    joint_names : list of str
        Joint names in configuration order (the same in both engines).
    q_min, q_max : ndarray, shape (n,)
        Joint limits read from the model [rad or m]; ``-inf`` / ``inf`` for an
        unlimited joint.
    """

    def __init__(
        self,
        pin_model: pin.Model,
        mj_model: mujoco.MjModel | None,
        path: Path | None,
        *,
        source: str | None = None,
        end_effector: str | None = None,
    ) -> None:
        self.path = None if path is None else Path(path)
        self.source = source or (f"model file {self.path}" if self.path else "the model")
        self.pin_model = pin_model
        self._mj = mj_model
        if mj_model is None:
            self.joint_names, self.q_min, self.q_max = _check_pin_model(pin_model, self.source)
        else:
            self.joint_names, self.q_min, self.q_max = _check_agreement(
                pin_model, mj_model, self.source
            )
        self.n = int(pin_model.nv)
        self._data_kin = pin_model.createData()
        self._data_dyn = pin_model.createData()
        self._data_acc = pin_model.createData()
        self._mj_data = None if mj_model is None else mujoco.MjData(mj_model)
        self._kin_key: bytes | None = None
        self._acc_key: bytes | None = None
        self._frame_ids: dict[str, int] = {}
        self._zeros = np.zeros(self.n)
        self._lower = np.tril_indices(self.n, -1)  # where crba leaves the lower triangle
        self._end_effector = None
        if end_effector is not None:
            if not isinstance(end_effector, str):
                raise InputError("end_effector", "a frame name (str)", type(end_effector).__name__)
            self.frame_id(end_effector)  # an InputError naming the frame if it is not one
            self._end_effector = end_effector
        if mj_model is not None:
            _check_placements(self, self.source)

    @property
    def mj_model(self) -> mujoco.MjModel:
        """The MuJoCo model (:class:`~contopt.exceptions.InputError` for a robot wrapped
        from a Pinocchio model alone: :meth:`from_pinocchio` without ``mj_model``)."""
        if self._mj is None:
            raise InputError(
                "mj_model",
                "a RobotModel with a MuJoCo model (from_mjcf, from_urdf, from_mujoco, or "
                "from_pinocchio(model, mj_model)) for simulation, collision capsules and the "
                "mj_* mirror",
                f"{self.source} wrapped without one",
            )
        return self._mj

    @property
    def has_mujoco(self) -> bool:
        """Whether the robot has its MuJoCo model (all but :meth:`from_pinocchio` without
        ``mj_model``)."""
        return self._mj is not None

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_mjcf(cls, path: str | Path) -> RobotModel:
        """Load an MJCF file in both engines.

        Parameters
        ----------
        path : str or Path
            The ``.xml`` file. Its top-level body should be an identity body (pin
            4.1.0 ignores its ``pos`` / ``quat``); a mismatch is detected and refused.

        Raises
        ------
        InputError
            If the file cannot be read, has a joint with ``nq != nv`` (free, ball,
            ...), or the two engines disagree.
        """
        p = _existing(path)
        try:
            mj_model = mujoco.MjModel.from_xml_path(str(p))
        except ValueError as exc:
            raise InputError(
                f"model file {p}", "an MJCF file MuJoCo can compile", str(exc)
            ) from exc
        _check_mj_joints(mj_model, f"model file {p}")
        try:
            pin_model = pin.buildModelFromMJCF(str(p))
        except (RuntimeError, ValueError) as exc:
            raise InputError(
                f"model file {p}", "an MJCF file Pinocchio can read", str(exc)
            ) from exc
        return cls(pin_model, mj_model, p)

    @classmethod
    def from_urdf(cls, path: str | Path) -> RobotModel:
        """Load a URDF file in both engines (MuJoCo compiles URDF natively).

        Parameters
        ----------
        path : str or Path
            The ``.urdf`` file. ``continuous`` joints are refused (Pinocchio makes them
            ``nq = 2, nv = 1``): give them limits and type ``revolute``.

        Raises
        ------
        InputError
            As :meth:`from_mjcf`.
        """
        p = _existing(path)
        try:
            pin_model = pin.buildModelFromUrdf(str(p))
        except (RuntimeError, ValueError) as exc:
            raise InputError(f"model file {p}", "a URDF file Pinocchio can read", str(exc)) from exc
        _check_pin_joints(pin_model, f"model file {p}")
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"model file {p}", "a readable UTF-8 URDF file", str(exc)) from exc
        stripped = _without_meshes(text, p)
        try:
            if stripped is None:
                mj_model = mujoco.MjModel.from_xml_path(str(p))
            else:
                mj_model = mujoco.MjModel.from_xml_string(stripped)
        except ValueError as exc:
            raise InputError(f"model file {p}", "a URDF file MuJoCo can compile", str(exc)) from exc
        # a URDF has no simulator options: those of the bundled models (MuJoCo's defaults
        # are a 2 ms step and the explicit Euler integrator)
        mj_model.opt.timestep = 0.001
        mj_model.opt.integrator = int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)
        return cls(pin_model, mj_model, p)

    @classmethod
    def from_pinocchio(
        cls,
        model: pin.Model,
        mj_model: mujoco.MjModel | None = None,
        *,
        end_effector: str | None = None,
    ) -> RobotModel:
        """Wrap a Pinocchio model already built (a pink user's ``configuration.model``).

        Parameters
        ----------
        model : pinocchio.Model
            A fixed-base model of one-degree-of-freedom joints (``nq == nv``: revolute
            or prismatic, no free flyer, no continuous joint). The robot keeps a copy
            (``pin_model``), with its own ``pinocchio.Data``: the caller's model and data
            are never written to.
        mj_model : mujoco.MjModel, optional
            The same robot in MuJoCo, checked as for a file (the same joints in the same
            order, limits, armatures, and the placement of every body and site of the
            same name); its gravity is then the copy's. Without it the robot has no
            MuJoCo half: kinematics and dynamics work, simulation, ``collision_capsules``
            and the ``mj_*`` mirror raise an :class:`~contopt.exceptions.InputError`.
        end_effector : str, optional
            The frame :attr:`end_effector` names (checked to be a frame of the model);
            default: as for a file.

        Raises
        ------
        InputError
            ``model`` is not a ``pinocchio.Model``, has a joint with ``nq != nv`` or of
            more than one degree of freedom, no joint, a joint whose lower limit exceeds
            its upper one, or disagrees with ``mj_model``; ``mj_model`` is not a
            ``mujoco.MjModel``; ``end_effector`` is not a frame.
        """
        if not isinstance(model, pin.Model):
            raise InputError("model", "a pinocchio.Model", type(model).__name__)
        if mj_model is not None and not isinstance(mj_model, mujoco.MjModel):
            raise InputError("mj_model", "None or a mujoco.MjModel", type(mj_model).__name__)
        source = f"pinocchio model {model.name!r}" if model.name else "pinocchio model"
        return cls(pin.Model(model), mj_model, None, source=source, end_effector=end_effector)

    @classmethod
    def from_mujoco(
        cls,
        mj_model: mujoco.MjModel,
        pin_model: pin.Model | None = None,
        *,
        end_effector: str | None = None,
    ) -> RobotModel:
        """Wrap a MuJoCo model already built (a mink user's ``configuration.model``) with
        the Pinocchio model of the same robot.

        Parameters
        ----------
        mj_model : mujoco.MjModel
            A fixed-base model of hinge and slide joints, kept as it is (with its own
            ``MjData``).
        pin_model : pinocchio.Model
            Required (None is refused, naming what to pass): the same robot in Pinocchio
            (``pin.buildModelFromMJCF`` of the file MuJoCo read), copied; the two are
            checked to agree as for a file (joints, order, limits, armatures, placements
            of the bodies and sites of the same name), and the copy takes MuJoCo's
            gravity. (An ``MjModel`` alone cannot be read back
            exactly: ``mj_saveLastXML`` writes six significant digits.)
        end_effector : str, optional
            As in :meth:`from_pinocchio`.

        Raises
        ------
        InputError
            ``mj_model`` is not a ``mujoco.MjModel`` or ``pin_model`` not a
            ``pinocchio.Model``; a joint is not a hinge or slide joint; the engines
            disagree; ``end_effector`` is not a frame.
        """
        if not isinstance(mj_model, mujoco.MjModel):
            raise InputError("mj_model", "a mujoco.MjModel", type(mj_model).__name__)
        if not isinstance(pin_model, pin.Model):
            raise InputError(
                "pin_model",
                "a pinocchio.Model of the same robot (pin.buildModelFromMJCF(path); an "
                "MjModel alone cannot be read back exactly)",
                type(pin_model).__name__,
            )
        return cls(
            pin.Model(pin_model), mj_model, None, source="mj_model", end_effector=end_effector
        )

    @classmethod
    def puma560(cls) -> RobotModel:
        """The bundled 6-joint PUMA 560 (``contopt/robot/models/puma560.xml``)."""
        with as_file(files("contopt.robot") / "models" / "puma560.xml") as p:
            return cls.from_mjcf(p)

    @classmethod
    def pa10(cls) -> RobotModel:
        """The bundled 7-joint Mitsubishi PA-10 (``contopt/robot/models/pa10.xml``)."""
        with as_file(files("contopt.robot") / "models" / "pa10.xml") as p:
            return cls.from_mjcf(p)

    # ------------------------------------------------------------------ helpers
    @property
    def end_effector(self) -> str:
        """Name of the end-effector frame: the one given to :meth:`from_pinocchio` or
        :meth:`from_mujoco` (``end_effector=``), else ``"ee"`` where the model has a frame of that
        name (the bundled models: their tool flange), else the last frame Pinocchio
        attaches to the last joint (a URDF's tool link, e.g. ``tool0``)."""
        if self._end_effector is not None:
            return self._end_effector
        if _has_frame(self.pin_model, "ee"):
            return "ee"
        last = self.pin_model.njoints - 1
        names = [
            f.name
            for f in self.pin_model.frames
            if f.parentJoint == last and f.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME)
        ]
        return str(names[-1]) if names else str(self.pin_model.names[last])

    def frame_id(self, frame: str) -> int:
        """Pinocchio frame id of ``frame`` (a site / OP_FRAME first, then a body, ...).

        Raises
        ------
        InputError
            If no frame has that name.
        """
        fid = self._frame_ids.get(frame)
        if fid is None:
            fid = _resolve_frame(self.pin_model, frame, self.source)
            self._frame_ids[frame] = fid
        return fid

    def check_q(self, q: ArrayLike, name: str = "q") -> FloatArray:
        """Return ``q`` as a finite float array of shape (n,) (raises InputError).

        A float64 array of the right shape whose sum is finite is returned as it is (one
        reduction: the builders call this at every step); anything else goes through
        the full check, which names what is wrong.
        """
        if (
            type(q) is np.ndarray
            and q.dtype == np.float64
            and q.shape == (self.n,)
            and math.isfinite(float(np.add.reduce(q)))
        ):
            return q
        return as_vector(q, name, self.n)

    def neutral(self) -> FloatArray:
        """Middle of the joint ranges (0 for unlimited joints), shape (n,)."""
        lo = np.where(np.isfinite(self.q_min), self.q_min, 0.0)
        hi = np.where(np.isfinite(self.q_max), self.q_max, 0.0)
        return 0.5 * (lo + hi)

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.0) -> FloatArray:
        """Uniform configuration inside the limits, shrunk by ``margin`` of each range.

        Unlimited joints are drawn in [-pi, pi]. Returns shape (n,).
        """
        lo = np.where(np.isfinite(self.q_min), self.q_min, -np.pi)
        hi = np.where(np.isfinite(self.q_max), self.q_max, np.pi)
        pad = margin * (hi - lo)
        return rng.uniform(lo + pad, hi - pad)

    def _vec(self, x: ArrayLike, name: str = "q") -> FloatArray:
        a = np.asarray(x, dtype=float)
        if a.shape != (self.n,):
            raise InputError(name, f"an array of shape ({self.n},)", f"shape {a.shape}")
        return a

    def _kinematics(self, q: ArrayLike) -> pin.Data:
        q = self._vec(q)
        key = q.tobytes()
        if key != self._kin_key:
            pin.computeJointJacobians(self.pin_model, self._data_kin, q)
            pin.updateFramePlacements(self.pin_model, self._data_kin)
            self._kin_key = key
        return self._data_kin

    # ------------------------------------------------------------------ pinocchio
    def frame_jacobian(
        self, q: ArrayLike, frame: str, reference: str = "local_world_aligned"
    ) -> FloatArray:
        """Frame Jacobian, shape (6, n), rows [linear; angular].

        Parameters
        ----------
        q : ndarray, shape (n,)
        frame : str
            A site, body or joint name.
        reference : {"local_world_aligned", "world", "local"}
            Pinocchio's reference frame. ``"local_world_aligned"`` (default): velocity of
            the frame origin and angular velocity, both in world axes; it equals MuJoCo's
            ``[jacp; jacr]`` of ``mj_jacSite`` / ``mj_jacBody``.
        """
        try:
            ref = _REFERENCES[reference]
        except KeyError:
            raise InputError(
                "reference", f"one of {sorted(_REFERENCES)}", repr(reference)
            ) from None
        fid = self.frame_id(frame)
        data = self._kinematics(q)
        # eigenpy returns a 6 x 1 matrix as a 1-D array: restore (6, n) for n = 1.
        return pin.getFrameJacobian(self.pin_model, data, fid, ref).reshape(6, self.n)

    def frame_placement(self, q: ArrayLike, frame: str) -> tuple[FloatArray, FloatArray]:
        """World placement of a frame: ``(R, p)`` with R (3, 3) and p (3,) [m]."""
        fid = self.frame_id(frame)
        M = self._kinematics(q).oMf[fid]
        return np.array(M.rotation), np.array(M.translation)

    def frames_placements_jacobians(
        self, q: ArrayLike, frames: list[str]
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Placements and LOCAL_WORLD_ALIGNED Jacobians of several frames at once.

        Returns
        -------
        R : ndarray, shape (k, 3, 3)
        p : ndarray, shape (k, 3)
        J : ndarray, shape (k, 6, n)
        """
        k = len(frames)
        R = np.empty((k, 3, 3))
        p = np.empty((k, 3))
        J = np.empty((k, 6, self.n))
        data = self._kinematics(q)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for i, f in enumerate(frames):
            fid = self.frame_id(f)
            M = data.oMf[fid]
            R[i] = M.rotation
            p[i] = M.translation
            J[i] = pin.getFrameJacobian(self.pin_model, data, fid, lwa).reshape(6, self.n)
        return R, p, J

    def frame_velocity(self, q: ArrayLike, dq: ArrayLike, frame: str) -> FloatArray:
        """``J(q) dq`` in LOCAL_WORLD_ALIGNED, shape (6,) [linear; angular]."""
        return self.frame_jacobian(q, frame) @ self._vec(dq, "dq")

    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """Joint-space mass matrix from ``crba``, armature included, shape (n, n).

        ``crba`` fills the upper triangle only; the result is symmetrised.
        """
        M = np.array(pin.crba(self.pin_model, self._data_dyn, self._vec(q)))
        lower = self._lower
        M[lower] = M.T[lower]
        return M

    def bias(self, q: ArrayLike, dq: ArrayLike) -> FloatArray:
        """Gravity + Coriolis/centrifugal torques ``rnea(q, dq, 0)``, shape (n,).

        Equals MuJoCo's ``qfrc_bias``; joint damping and other passive forces are not
        included (MuJoCo keeps them in ``qfrc_passive``).
        """
        qv, dqv = self._vec(q), self._vec(dq, "dq")
        return np.array(pin.rnea(self.pin_model, self._data_dyn, qv, dqv, self._zeros))

    def gravity(self, q: ArrayLike) -> FloatArray:
        """Gravity torques ``g(q)``, shape (n,)."""
        return np.array(pin.computeGeneralizedGravity(self.pin_model, self._data_dyn, self._vec(q)))

    def jacobian_time_variation_times_dq(
        self, q: ArrayLike, dq: ArrayLike, frame: str
    ) -> FloatArray:
        r""":math:`\dot J \dot q` of the LOCAL_WORLD_ALIGNED Jacobian, shape (6,).

        The frame's classical acceleration at zero joint acceleration: linear part
        :math:`\ddot p - J_v \ddot q`, angular part :math:`\dot\omega - J_\omega\ddot q`,
        so that ``J qdd + dJ dq`` is the frame's acceleration [m/s^2; rad/s^2].
        """
        fid = self.frame_id(frame)
        data = self._accelerations(q, dq)
        a = pin.getFrameClassicalAcceleration(
            self.pin_model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        return np.array(a.vector)

    def frame_local_acceleration_at_zero_qdd(
        self, q: ArrayLike, dq: ArrayLike, frame: str
    ) -> FloatArray:
        r""":math:`\dot J_{\text{local}}\dot q`, shape (6,): the derivative of the body
        twist :math:`J_{\text{local}}\dot q` at zero joint acceleration (Pinocchio's
        spatial acceleration in the LOCAL frame)."""
        fid = self.frame_id(frame)
        data = self._accelerations(q, dq)
        a = pin.getFrameAcceleration(self.pin_model, data, fid, pin.ReferenceFrame.LOCAL)
        return np.array(a.vector)

    def _accelerations(self, q: ArrayLike, dq: ArrayLike) -> pin.Data:
        q, dq = self._vec(q), self._vec(dq, "dq")
        key = q.tobytes() + dq.tobytes()
        if key != self._acc_key:
            pin.forwardKinematics(self.pin_model, self._data_acc, q, dq, self._zeros)
            self._acc_key = key
        return self._data_acc

    def frame_spatial_velocity_acceleration(
        self, q: ArrayLike, dq: ArrayLike, frame: str
    ) -> tuple[FloatArray, FloatArray]:
        """``(J dq, dJ dq)`` of a frame in LOCAL_WORLD_ALIGNED, each shape (6,)."""
        fid = self.frame_id(frame)
        data = self._accelerations(q, dq)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        v = pin.getFrameVelocity(self.pin_model, data, fid, lwa)
        a = pin.getFrameClassicalAcceleration(self.pin_model, data, fid, lwa)
        return np.array(v.vector), np.array(a.vector)

    # ------------------------------------------------------------------ geometry
    def collision_capsules(self, bodies: Iterable[str] | None = None) -> list[Capsule]:
        """The moving capsule and sphere geoms of the MuJoCo model, as :class:`Capsule`.

        Parameters
        ----------
        bodies : iterable of str, optional
            Keep only geoms of these bodies (default: every body that moves).

        Returns
        -------
        list of Capsule
            End points in the body frame (also a pinocchio BODY frame of the same name).
        """
        m = self.mj_model
        wanted = None if bodies is None else set(bodies)
        out: list[Capsule] = []
        for g in range(m.ngeom):
            gtype = int(m.geom_type[g])
            if gtype not in (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE)):
                continue
            body = int(m.geom_bodyid[g])
            if int(m.body_weldid[body]) == 0:  # welded to the world: never moves
                continue
            bname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body)
            if wanted is not None and bname not in wanted:
                continue
            if bname is None or not _has_frame(self.pin_model, bname):
                raise InputError(
                    self.source,
                    f"a pinocchio frame for the body of geom {g}",
                    f"body {bname!r} is not a pinocchio frame",
                )
            pos = np.array(m.geom_pos[g])
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, m.geom_quat[g])
            half = float(m.geom_size[g, 1]) if gtype == int(mujoco.mjtGeom.mjGEOM_CAPSULE) else 0.0
            axis = R.reshape(3, 3)[:, 2]
            gname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
            out.append(
                Capsule(
                    bname, pos - half * axis, pos + half * axis, float(m.geom_size[g, 0]), gname
                )
            )
        if wanted is not None:
            found = {c.frame for c in out}
            missing = sorted(wanted - found)
            if missing:
                raise InputError(
                    "bodies", "bodies that carry capsule or sphere geoms", repr(missing)
                )
        return out

    # ------------------------------------------------------------------ mujoco mirror
    def _mj_forward(self, q: ArrayLike, dq: ArrayLike | None = None) -> mujoco.MjData:
        m = self.mj_model  # an InputError without a MuJoCo model
        d = self._mj_data
        assert d is not None  # made with the model
        d.qpos[:] = self._vec(q)
        d.qvel[:] = 0.0 if dq is None else self._vec(dq, "dq")
        mujoco.mj_forward(m, d)
        return d

    def _mj_object(self, name: str) -> tuple[str, int]:
        sid = mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_SITE, name)
        if sid >= 0:
            return "site", sid
        bid = mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid >= 0:
            return "body", bid
        raise InputError("frame", f"a MuJoCo site or body of {self.source}", repr(name))

    def mj_frame_jacobian(self, q: ArrayLike, name: str) -> FloatArray:
        """MuJoCo ``[jacp; jacr]`` of a site (``mj_jacSite``) or body (``mj_jacBody``), (6, n)."""
        kind, i = self._mj_object(name)
        d = self._mj_forward(q)
        jacp = np.zeros((3, self.mj_model.nv))
        jacr = np.zeros((3, self.mj_model.nv))
        if kind == "site":
            mujoco.mj_jacSite(self.mj_model, d, jacp, jacr, i)
        else:
            mujoco.mj_jacBody(self.mj_model, d, jacp, jacr, i)
        return np.vstack([jacp, jacr])

    def mj_frame_placement(self, q: ArrayLike, name: str) -> tuple[FloatArray, FloatArray]:
        """MuJoCo world placement ``(R (3, 3), p (3,))`` of a site or body."""
        kind, i = self._mj_object(name)
        d = self._mj_forward(q)
        if kind == "site":
            return d.site_xmat[i].reshape(3, 3).copy(), d.site_xpos[i].copy()
        return d.xmat[i].reshape(3, 3).copy(), d.xpos[i].copy()

    def mj_mass_matrix(self, q: ArrayLike) -> FloatArray:
        """MuJoCo dense mass matrix (``mj_fullM(m, d, dst)``, MuJoCo 4 API), (n, n)."""
        d = self._mj_forward(q)
        M = np.zeros((self.mj_model.nv, self.mj_model.nv))
        mujoco.mj_fullM(self.mj_model, d, M)
        return M

    def mj_bias(self, q: ArrayLike, dq: ArrayLike) -> FloatArray:
        """MuJoCo ``qfrc_bias`` (gravity + Coriolis, no damping), shape (n,)."""
        return self._mj_forward(q, dq).qfrc_bias.copy()

    def __repr__(self) -> str:
        label = self.path.name if self.path is not None else self.source
        return f"RobotModel({label!r}, n={self.n}, joints={self.joint_names})"


# ---------------------------------------------------------------------- load-time checks
def _existing(path: str | Path) -> Path:
    p = Path(path)
    if not p.is_file():
        raise InputError("path", "an existing model file", str(p))
    return p


def _without_meshes(text: str, path: Path) -> str | None:
    """The URDF without its ``<visual>`` / ``<collision>`` elements if they use meshes.

    MuJoCo's URDF compiler resolves mesh files relative to the file and does not know
    ROS ``package://`` URIs; contopt needs only the kinematics and inertias (Pinocchio's
    URDF reader does not load geometry either), so the MuJoCo copy of such a model has no
    geometry (no contacts). Returns None when the file has no mesh (MuJoCo reads it as
    it is).
    """
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise InputError(f"model file {path}", "a well-formed URDF (XML) file", str(exc)) from exc
    if root.find(".//mesh") is None:
        return None
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for child in link.findall(tag):
                link.remove(child)
    return ET.tostring(root, encoding="unicode")


def _check_mj_joints(m: mujoco.MjModel, where: str) -> None:
    ok = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    for j in range(m.njnt):
        if int(m.jnt_type[j]) not in ok:
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"
            kind = mujoco.mjtJoint(int(m.jnt_type[j])).name
            raise InputError(
                where,
                "hinge or slide joints only (nq == nv, a fixed base)",
                f"joint {name!r} of type {kind}",
            )


def _check_pin_joints(model: pin.Model, where: str) -> None:
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.shortname() == "JointModelComposite":
            raise InputError(
                where,
                "one joint per body (Pinocchio merges the joints of one MJCF body into a "
                "composite joint that MuJoCo does not have): give each joint its own body",
                f"composite joint {model.names[j]!r} with nq={jm.nq}, nv={jm.nv}",
            )
        if jm.nq != jm.nv or jm.nv != 1:
            raise InputError(
                where,
                "one-degree-of-freedom joints with nq == nv (revolute / prismatic with limits)",
                f"joint {model.names[j]!r} ({jm.shortname()}, nq={jm.nq}, nv={jm.nv})",
            )


def _check_pin_model(pm: pin.Model, where: str) -> tuple[list[str], FloatArray, FloatArray]:
    """The joint names and limits of a Pinocchio model used without MuJoCo (its entries
    of magnitude 1e300 or more, Pinocchio's "no limit", read as infinite)."""
    _check_pin_joints(pm, where)
    if pm.nv == 0:
        raise InputError(where, "a model with at least one joint", "none")
    names = [str(pm.names[j]) for j in range(1, pm.njoints)]
    idx = np.array([pm.joints[j].idx_q for j in range(1, pm.njoints)])
    if not np.array_equal(idx, np.arange(len(names))):
        raise InputError(where, "joint i at configuration index i", f"indices {idx.tolist()}")
    lo = np.array(pm.lowerPositionLimit, dtype=float)
    up = np.array(pm.upperPositionLimit, dtype=float)
    lo[lo <= -1e300] = -np.inf
    up[up >= 1e300] = np.inf
    bad = np.flatnonzero(~(lo <= up))
    if bad.size:
        k = int(bad[0])
        raise InputError(
            where,
            "lower position limits <= upper ones",
            f"joint {names[k]!r}: [{lo[k]:.9g}, {up[k]:.9g}]",
        )
    return names, lo, up


def _check_agreement(
    pm: pin.Model, mm: mujoco.MjModel, where: str
) -> tuple[list[str], FloatArray, FloatArray]:
    _check_pin_joints(pm, where)
    _check_mj_joints(mm, where)
    pin_names = [str(pm.names[j]) for j in range(1, pm.njoints)]
    mj_names = [mujoco.mj_id2name(mm, mujoco.mjtObj.mjOBJ_JOINT, j) or "" for j in range(mm.njnt)]
    if pin_names != mj_names:
        raise InputError(
            where,
            "the same joints in the same order in Pinocchio and MuJoCo",
            f"pinocchio {pin_names}, mujoco {mj_names}",
        )
    n = len(pin_names)
    if not (pm.nq == pm.nv == mm.nq == mm.nv == n):
        raise InputError(
            where,
            "nq == nv == number of joints in both engines",
            f"pinocchio nq={pm.nq} nv={pm.nv}, mujoco nq={mm.nq} nv={mm.nv}, {n} joints",
        )
    idx = np.arange(n)
    pin_q = np.array([pm.joints[j].idx_q for j in range(1, pm.njoints)])
    if not (
        np.array_equal(pin_q, idx)
        and np.array_equal(mm.jnt_qposadr, idx)
        and np.array_equal(mm.jnt_dofadr, idx)
    ):
        raise InputError(where, "joint i at configuration index i in both engines")
    limited = np.asarray(mm.jnt_limited, dtype=bool)
    q_min = np.where(limited, mm.jnt_range[:, 0], -np.inf)
    q_max = np.where(limited, mm.jnt_range[:, 1], np.inf)
    for i in np.flatnonzero(limited):
        pin_lim = (pm.lowerPositionLimit[i], pm.upperPositionLimit[i])
        if abs(pin_lim[0] - q_min[i]) > 1e-9 or abs(pin_lim[1] - q_max[i]) > 1e-9:
            raise InputError(
                where,
                "the same joint limits in both engines",
                f"joint {pin_names[i]!r}: pinocchio [{pin_lim[0]:.9g}, {pin_lim[1]:.9g}], "
                f"mujoco [{q_min[i]:.9g}, {q_max[i]:.9g}]",
            )
    arm_pin = np.asarray(pm.armature, dtype=float)
    arm_mj = np.asarray(mm.dof_armature, dtype=float)
    bad = np.flatnonzero(np.abs(arm_pin - arm_mj) > 1e-12)
    if bad.size:
        k = int(bad[0])
        raise InputError(
            where,
            "the same armature (rotor inertia) in both engines",
            f"joint {pin_names[k]!r}: pinocchio {arm_pin[k]:g}, mujoco {arm_mj[k]:g}",
        )
    # MuJoCo's <option gravity> is the reference; Pinocchio's MJCF loader does not read it.
    pm.gravity = pin.Motion(np.asarray(mm.opt.gravity, dtype=float), np.zeros(3))
    return pin_names, q_min.astype(float), q_max.astype(float)


def _has_frame(model: pin.Model, name: str) -> bool:
    return any(f.name == name for f in model.frames)


def _frame_of_type(model: pin.Model, name: str, ftype: pin.FrameType) -> int:
    for i, f in enumerate(model.frames):
        if f.name == name and f.type == ftype:
            return i
    return -1


def _resolve_frame(model: pin.Model, name: str, source: str) -> int:
    candidates = [(f.type, i) for i, f in enumerate(model.frames) if f.name == name]
    if not candidates:
        raise InputError("frame", f"a frame (site, body or joint) of {source}", repr(name))
    for t in _FRAME_PREFERENCE:
        for ft, i in candidates:
            if ft == t:
                return i
    return candidates[0][1]


def _check_placements(robot: RobotModel, where: str) -> None:
    """Compare every named MuJoCo body and site with the pinocchio frame of that name."""
    m = robot.mj_model
    pm = robot.pin_model
    names: list[tuple[str, int, int, int]] = []  # (name, mj body, mj site, pin frame)
    for b in range(1, m.nbody):
        nm = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        fid = _frame_of_type(pm, nm, pin.FrameType.BODY) if nm else -1
        if fid >= 0:
            names.append((nm, b, -1, fid))
    for s in range(m.nsite):
        nm = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, s)
        fid = _frame_of_type(pm, nm, pin.FrameType.OP_FRAME) if nm else -1
        if fid >= 0:
            names.append((nm, -1, s, fid))
    rng = np.random.default_rng(0)
    for q in (robot.neutral(), robot.random_configuration(rng, 0.1)):
        d = robot._mj_forward(q)
        data = robot._kinematics(q)
        for nm, b, s, fid in names:
            p_mj = d.xpos[b] if b >= 0 else d.site_xpos[s]
            R_mj = (d.xmat[b] if b >= 0 else d.site_xmat[s]).reshape(3, 3)
            M = data.oMf[fid]
            err = max(
                float(np.abs(M.translation - p_mj).max()), float(np.abs(M.rotation - R_mj).max())
            )
            if err > _PLACEMENT_TOL:
                raise InputError(
                    where,
                    f"Pinocchio and MuJoCo to place {nm!r} identically",
                    f"a difference of {err:.3g} (pin 4.1.0's MJCF loader ignores pos/quat of the "
                    "top-level body: wrap it in an identity body)",
                )
