"""A robot's rigid-body model for MuJoCo, compiled from its URDF.

MuJoCo compiles URDF itself; before it does, the URDF loses its visual and
collision elements (the simulated robot tracks joint setpoints with contacts
off: collisions are the export check's job, and meshes need not resolve), and
every column of the recording gets one joint-space actuator

    τ = kp (q_ref − q) − kd q̇ + u ,  clipped to ±effort limit,

written as a MuJoCo "general" actuator (fixed gain kp on the control, affine
bias −kp q − kd q̇) so that the control vector ``ctrl = q_ref + u / kp``
carries the PD target, the velocity term kd q̇_ref and the feed-forward
torque in one number, MuJoCo clips the total at ``forcerange`` and the
``implicitfast`` integrator takes the damping implicitly (stable at 500 Hz
even for the WAM's light wrist). An ``actuatorfrc`` sensor per actuator
reports the applied (clipped) torque.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from app.robots import Robot

__all__ = ["Plant", "build_plant", "effort_limits_of", "pd_gains_of"]

FloatArray = NDArray[np.float64]

#: closed-loop bandwidth (Hz) and damping ratio of the gains derived for a robot without published ones
DEFAULT_BANDWIDTH_HZ = 15.0
DEFAULT_DAMPING = 1.0


@dataclass(frozen=True)
class Plant:
    """A compiled MuJoCo model of one robot and how its columns map onto it.

    Attributes
    ----------
    model : mujoco.MjModel
        Timestep = the control period (1 / rate_hz), contacts off.
    qpos_index, dof_index : ndarray of int, shape (n,)
        Where column j of the robot's ``q`` lives in ``qpos`` / ``qvel``.
    kp, kd : ndarray, shape (n,)
        PD gains, N·m/rad and N·m·s/rad (N/m, N·s/m for prismatic joints).
    effort_limits : ndarray, shape (n,)
        |τ| bound per column, N·m (inf when unknown).
    hold : ndarray, shape (model.nu,)
        Controls of actuators no column drives (joints the recording lacks,
        held at 0 clipped into their range); the first n controls are the columns'.
    """

    model: mujoco.MjModel
    qpos_index: NDArray[np.intp]
    dof_index: NDArray[np.intp]
    kp: FloatArray
    kd: FloatArray
    effort_limits: FloatArray
    hold: FloatArray

    @property
    def n(self) -> int:
        """Number of driven columns."""
        return int(self.qpos_index.size)


def effort_limits_of(robot: Robot) -> FloatArray:
    """|τ| limits per column, N·m: robot.json's ``effort_limits``, else the URDF's ``effort``, else inf.

    Parameters
    ----------
    robot : Robot

    Returns
    -------
    ndarray, shape (n,)
    """
    given = robot.info.get("effort_limits")
    if given is not None and len(given) == robot.n_joints:
        return np.abs(np.asarray(given, dtype=np.float64))
    out = np.full(robot.n_joints, np.inf)
    for j, name in enumerate(robot.urdf_joint_names):
        joint = robot.urdf.joint_map.get(name)
        effort = getattr(getattr(joint, "limit", None), "effort", None)
        if effort is not None and float(effort) > 0:
            out[j] = float(effort)
    return out


def pd_gains_of(robot: Robot, mass_diagonal: FloatArray) -> tuple[FloatArray, FloatArray]:
    """PD gains per column: robot.json's ``pd_gains`` when given, else derived from the inertia.

    The derived gains place each joint, taken alone with its diagonal
    joint-space inertia M_jj at the home posture, at ``DEFAULT_BANDWIDTH_HZ``
    with damping ratio ``DEFAULT_DAMPING``: kp = M ω², kd = 2 ζ M ω.

    Parameters
    ----------
    robot : Robot
    mass_diagonal : ndarray, shape (n,)
        M_jj at home, kg·m².

    Returns
    -------
    kp, kd : ndarray, shape (n,)
    """
    gains = robot.info.get("pd_gains")
    if isinstance(gains, dict) and len(gains.get("kp", [])) == robot.n_joints == len(gains.get("kd", [])):
        return np.asarray(gains["kp"], dtype=np.float64), np.asarray(gains["kd"], dtype=np.float64)
    omega = 2.0 * np.pi * DEFAULT_BANDWIDTH_HZ
    m = np.maximum(np.asarray(mass_diagonal, dtype=np.float64), 1e-6)
    return m * omega**2, 2.0 * DEFAULT_DAMPING * m * omega


def _bare_urdf(robot: Robot) -> str:
    """The robot's URDF text without visuals and collisions, with MuJoCo compiler options."""
    tree = ET.parse(robot.urdf_path)
    root = tree.getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for el in root.findall("mujoco"):
        root.remove(el)
    ext = ET.Element("mujoco")
    ET.SubElement(ext, "compiler", inertiafromgeom="false", fusestatic="true", discardvisual="true",
                  balanceinertia="true")
    root.insert(0, ext)
    return ET.tostring(root, encoding="unicode")


log = logging.getLogger(__name__)


def _log_mujoco_warning(message: str | bytes) -> None:
    """MuJoCo's warnings go to this module's logger instead of MuJoCo's default,
    which appends them to a ``MUJOCO_LOG.TXT`` in the user's working directory."""
    text = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
    log.warning("mujoco: %s", text.strip())


def route_mujoco_warnings() -> None:
    """Install :func:`_log_mujoco_warning` as MuJoCo's warning handler unless the
    program already set one of its own (called before every compile)."""
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_log_mujoco_warning)


def build_plant(robot: Robot, *, rate_hz: float = 500.0, kp: FloatArray | None = None,
                kd: FloatArray | None = None) -> Plant:
    """Compile the robot's URDF into a MuJoCo model with one PD actuator per column.

    Parameters
    ----------
    robot : Robot
        From :func:`app.robots.get_robot` / :func:`app.robots.load_robot`.
    rate_hz : float
        Control rate; the physics step is 1 / rate_hz, s.
    kp, kd : ndarray (n,), optional
        Gains overriding :func:`pd_gains_of`.

    Returns
    -------
    Plant

    Raises
    ------
    ValueError
        When the URDF cannot be compiled (e.g. a moving link without
        ``<inertial>``: the simulated robot needs masses), naming the file.
    """
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise ValueError(f"rate_hz is {rate_hz}; expected a positive number of Hz")
    route_mujoco_warnings()
    try:
        spec = mujoco.MjSpec.from_string(_bare_urdf(robot))
        spec.option.timestep = 1.0 / float(rate_hz)
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        probe = spec.compile()
    except Exception as err:  # noqa: BLE001 - mujoco raises ValueError or its own errors
        raise ValueError(f"{robot.urdf_path}: MuJoCo cannot build the simulated robot ({err}); the "
                         "simulation needs <inertial> (mass, inertia) on every moving link") from None
    names = [mujoco.mj_id2name(probe, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(probe.njnt)]
    missing = [j for j in robot.urdf_joint_names if j not in names]
    if missing:
        raise ValueError(f"{robot.urdf_path}: MuJoCo's model has no joint {missing[0]!r}")
    jid = np.array([names.index(j) for j in robot.urdf_joint_names], dtype=np.intp)
    qpos_index = probe.jnt_qposadr[jid].astype(np.intp)
    dof_index = probe.jnt_dofadr[jid].astype(np.intp)
    data = mujoco.MjData(probe)
    data.qpos[qpos_index] = np.clip(robot.home, robot.lower, robot.upper)
    mujoco.mj_forward(probe, data)
    full = np.zeros((probe.nv, probe.nv))
    mujoco.mj_fullM(probe, data, full)
    gains_kp, gains_kd = pd_gains_of(robot, np.diag(full)[dof_index])
    kp_ = np.asarray(kp, dtype=np.float64) if kp is not None else gains_kp
    kd_ = np.asarray(kd, dtype=np.float64) if kd is not None else gains_kd
    if kp_.shape != (robot.n_joints,) or kd_.shape != (robot.n_joints,) or not (kp_ > 0).all() or (kd_ < 0).any():
        raise ValueError(f"PD gains must be {robot.n_joints} values each, kp > 0 and kd >= 0")
    effort = effort_limits_of(robot)
    driven = list(jid)
    extra = [i for i in range(probe.njnt)
             if i not in driven and probe.jnt_type[i] in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)]
    hold = []
    for k, i in enumerate(driven + extra):
        act = spec.add_actuator()
        act.name = f"pd_{names[i]}"
        act.target = names[i]
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        p_gain = kp_[k] if k < len(driven) else 10.0 * float(np.median(kp_))
        d_gain = kd_[k] if k < len(driven) else 10.0 * float(np.median(kd_))
        gain = np.zeros(10)
        gain[0] = p_gain
        bias = np.zeros(10)
        bias[1], bias[2] = -p_gain, -d_gain
        act.gainprm, act.biasprm = gain, bias
        limit = effort[k] if k < len(driven) else np.inf
        if np.isfinite(limit):
            act.forcelimited = True
            act.forcerange = [-float(limit), float(limit)]
        if k >= len(driven):
            lo, hi = probe.jnt_range[i] if probe.jnt_limited[i] else (-np.inf, np.inf)
            hold.append(float(np.clip(0.0, lo, hi)))
        sensor = spec.add_sensor()
        sensor.type = mujoco.mjtSensor.mjSENS_ACTUATORFRC
        sensor.objtype = mujoco.mjtObj.mjOBJ_ACTUATOR
        sensor.objname = act.name
    model = spec.compile()
    return Plant(model=model, qpos_index=qpos_index, dof_index=dof_index, kp=kp_, kd=kd_,
                 effort_limits=effort, hold=np.asarray(hold, dtype=np.float64))
