#!/usr/bin/env python3
"""Generate the Barrett WAM 7-DoF URDFs (with racket and ball holder) from the facts.

Every number of the model lives in this file, next to its source tag; the
tags are explained in ``README.md`` beside it (they follow
``shared/robots-facts/barrett-wam.md``). Nothing third-party is copied: the
kinematic chain is written from the Barrett DH table, the link shapes are
plain primitives (cylinders, spheres, boxes) sized after the bounding extents
listed in the facts.

Run once after changing a number; the outputs are committed::

    .venv/bin/python robots/wam7/build.py

Outputs (next to this file)
---------------------------
wam7_lab.urdf
    The arm as mounted in the table-tennis lab: hanging from its mount, in the
    SL world frame the recordings use (fixed joint ``world -> base`` with rpy
    (pi, 0, -pi/2); z up, table toward -y).
wam7_upright.urdf
    The same arm standing upright on its mounting face (identity mount).
robot.json
    The metadata the registry (``app/robots/registry.py``) reads: joint
    names in recording order and their SL aliases, home posture, limits,
    velocity/acceleration bounds, the frame to trace, named frames, sources.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

HERE = Path(__file__).resolve().parent
PI = math.pi
HALF_PI = math.pi / 2.0

# --------------------------------------------------------------------------
# Joints: clear names, SL aliases, kinematics (URDF recipe) and limits.
# Recording order = J1 .. J7 (SL dumps are 7 unnamed columns in this order).
# --------------------------------------------------------------------------
#: (URDF name, SL name, Barrett description)           [M Table 5, LB, facts §1]
JOINTS = [
    ("j1_base_yaw", "SFE", "J1 base yaw"),
    ("j2_shoulder_pitch", "SAA", "J2 shoulder pitch"),
    ("j3_upper_arm_twist", "HR", "J3 upper-arm twist"),
    ("j4_elbow", "EB", "J4 elbow"),
    ("j5_wrist_yaw", "WR", "J5 wrist yaw"),
    ("j6_wrist_pitch", "WFE", "J6 wrist pitch"),
    ("j7_wrist_twist", "WAA", "J7 wrist twist (palm)"),
]

#: Base height: mounting face to the shoulder point along J1.
#: [JHU base_yaw_joint origin z; SL ZSFE "z height of SAA axis above ground"]
BASE_TO_SHOULDER = 0.346
#: Upper arm d3, elbow offset a3 = -a4, forearm d5, tool plate d7.  [M Table 5, LB]
D3, A3, D5, D7 = 0.55, 0.045, 0.30, 0.06
#: SL end effector = racket centre, 0.30 beyond the wrist centre along J7.
#: [LSDP barrett_wam_kinematics.py eff (0,0,0.30); TG BarrettWAM.m calcRacketState]
EFF_FROM_WRIST = 0.30
#: Ball holder in the racket frame: 0.14 along racket y, 0.05 along racket z.
#: [LSDP process_movement.py compute_kinematics(align=True)]
HOLDER_IN_RACKET = (0.0, 0.14, 0.05)

#: Joint origins in the parent link frame (xyz, rpy): the facts' URDF recipe,
#: equivalent to Barrett standard DH T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i).
JOINT_ORIGINS = [
    ((0.0, 0.0, BASE_TO_SHOULDER), (0.0, 0.0, 0.0)),  # J1 base -> link1
    ((0.0, 0.0, 0.0), (-HALF_PI, 0.0, 0.0)),  # J2 link1 -> link2 (alpha1 = -pi/2)
    ((0.0, 0.0, 0.0), (HALF_PI, 0.0, 0.0)),  # J3 link2 -> link3 (alpha2 = +pi/2)
    ((A3, 0.0, D3), (-HALF_PI, 0.0, 0.0)),  # J4 link3 -> link4 (d3, a3, alpha3)
    ((-A3, 0.0, 0.0), (HALF_PI, 0.0, 0.0)),  # J5 link4 -> link5 (a4, alpha4)
    ((0.0, 0.0, D5), (-HALF_PI, 0.0, 0.0)),  # J6 link5 -> link6 (d5, alpha5)
    ((0.0, 0.0, 0.0), (HALF_PI, 0.0, 0.0)),  # J7 link6 -> link7 (alpha6)
]

#: Position limits, rad: Barrett WAM manual D1001 Table 6 (the mechanical
#: ranges). These go into the URDF and are the robot's lower/upper.
MANUAL_LIMITS = [
    (-2.6, 2.6),
    (-2.0, 2.0),
    (-2.8, 2.8),
    (-0.9, 3.1),
    (-4.76, 1.24),
    (-1.6, 1.6),
    (-3.0, 3.0),
]
#: The table-tennis lab's software limits (SL Limits.cfg, TG initializeWAM.m);
#: the lab planner subtracts a further 0.05 rad slack from each.  [OP, TG]
LAB_LIMITS = [
    (-2.6, 2.6),
    (-2.0, 2.0),
    (-2.8, 2.8),
    (-0.9, 3.1),
    (-4.8, 1.3),
    (-1.6, 1.6),
    (-2.2, 2.2),
]
LAB_LIMIT_SLACK = 0.05
#: Lab planner bounds |qdot| <= 10 rad/s, |qddot| <= 200 rad/s^2 (Barrett
#: publishes no per-joint velocity limits).  [OP include/optim/optim.h; TG]
VELOCITY_LIMIT = 10.0
ACCELERATION_LIMIT = 200.0
#: Torque limits, N m, written as the URDF effort attribute.  [TG CON.u.max]
EFFORT_LIMITS = [75.0, 125.0, 39.0, 30.0, 3.0, 4.0, 1.0]

#: Link inertial parameters, links 1..7, as published in libbarrett's
#: config/wam7w.conf ("From inertial specifications Sept 2008"), each in the
#: link's DH frame i (the frame after T_i, at the next joint): mass kg, centre
#: of mass m, inertia tensor about the centre of mass kg m^2 (row-major, the
#: upper triangle ixx ixy ixz iyy iyz izz). :func:`_inertial` moves them into
#: the URDF link frame (which sits before the link's Tz(d) Tx(a) Rx(alpha)).
#: The base (fixed), the tool plate and the racket have no published values
#: and carry none: the racket's mass is left out of the dynamics.  [LB]
INERTIALS = [
    (10.7677, (-4.43e-3, 121.89e-3, -0.66e-3),
     (134880.33e-6, -2130.41e-6, -124.85e-6, 113283.69e-6, 685.55e-6, 90463.30e-6)),
    (3.8749, (-2.37e-3, 31.06e-3, 15.42e-3),
     (21409.58e-6, 271.72e-6, 24.61e-6, 13778.75e-6, -1819.20e-6, 15589.06e-6)),
    (1.8023, (-38.26e-3, 207.51e-3, 0.03e-3),
     (59110.77e-6, -2496.12e-6, 7.38e-6, 3245.50e-6, -17.67e-6, 59270.43e-6)),
    (2.17266212, (0.00553408, 0.00006822, 0.11927695),
     (0.01067491, 0.00004503, -0.00135557, 0.01058659, -0.00011002, 0.00282036)),
    (0.35655692, (0.00005483, 0.02886286, 0.00148493),
     (0.00037112, -0.00000008, -0.00000003, 0.00019434, -0.00001613, 0.00038209)),
    (0.40915886, (-0.00005923, -0.01686123, 0.02419052),
     (0.00054889, 0.00000019, -0.00000010, 0.00023846, -0.00004430, 0.00045133)),
    (0.07548270, (0.00014836, 0.00007252, -0.00335185),
     (0.00003911, 0.00000019, 0.00000000, 0.00003877, 0.00000000, 0.00007614)),
]
#: DH (d_i, a_i, alpha_i) of link i [LB wam7w.conf kinematics]; d7 = 0.0609
#: there (the URDF's tool plate uses the manual's 0.06, facts §1).
DH_LINKS = [
    (0.0, 0.0, -HALF_PI),
    (0.0, 0.0, HALF_PI),
    (D3, A3, -HALF_PI),
    (0.0, -A3, HALF_PI),
    (D5, 0.0, -HALF_PI),
    (0.0, 0.0, HALF_PI),
    (0.0609, 0.0, 0.0),
]

#: Joint-space PD gains of the WAM's own position controller, kp N m/rad and
#: kd N m s/rad per joint (libbarrett joint_position_control; its small ki is
#: left out). The simulated WAM (app/execute) uses them.  [LB wam7w.conf]
PD_GAINS = {
    "kp": [900.0, 2500.0, 600.0, 500.0, 50.0, 50.0, 8.0],
    "kd": [10.0, 20.0, 5.0, 2.0, 0.5, 0.5, 0.05],
    "source": "LB joint_position_control (kp, kd; ki left out)",
}

#: Postures, rad.  [TG load/initializeWAM.m; OP tests; LB wam7w.conf]
POSTURES = {
    "rest_right": [1.0, -0.2, -0.1, 1.8, -1.57, 0.1, 0.3],
    "rest_centre": [0.0, 0.0, 0.0, 1.5, -1.75, 0.0, 0.0],
    "rest_left": [-1.0, 0.0, 0.0, 1.5, -1.57, 0.1, 0.3],
    "barrett_home": [0.0, -1.9, 0.0, 3.14, 0.0, 0.0, 0.0],
    "zeros": [0.0] * 7,
}
HOME = "rest_right"  # the lab "right" rest posture: the dashboard default

#: Mounts: fixed joint world -> base (xyz, rpy).
#: lab: p_SL = R p_mount with R = Rx(180 deg) Rz(90 deg)   [TG loadNominalBarrettValues.m base quaternion (0,1,0,0); facts §4]
MOUNTS = {
    "lab": ((0.0, 0.0, 0.0), (PI, 0.0, -HALF_PI)),
    "upright": ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
}

# --------------------------------------------------------------------------
# Look: materials and primitive shapes (display only; approximate extents
# rounded from the public CAD meshes' bounding boxes [JHU], facts §5).
# --------------------------------------------------------------------------
MATERIALS = {
    "wam_light": (0.86, 0.87, 0.88, 1.0),  # light links
    "wam_dark": (0.17, 0.18, 0.20, 1.0),  # joint housings
    "wam_metal": (0.62, 0.64, 0.67, 1.0),  # tool plate, racket bar
    "racket_red": (0.80, 0.07, 0.07, 1.0),
    "racket_black": (0.04, 0.04, 0.04, 1.0),
    "holder": (0.95, 0.78, 0.25, 1.0),
}

# Each visual: (kind, size, xyz, rpy, material). kind "box" size = (x, y, z)
# extents; "cylinder" size = (radius, length) along local z; "sphere" (radius,).
R90 = (HALF_PI, 0.0, 0.0)  # cylinder axis from z onto -y
ZERO = (0.0, 0.0, 0.0)
VISUALS: dict[str, list[tuple]] = {
    "base": [
        ("box", (0.36, 0.28, 0.16), (-0.04, 0.0, 0.08), ZERO, "wam_dark"),
    ],
    "link1": [  # shoulder housing around J1: z -0.19..+0.09, x +-0.14, y +-0.17
        ("cylinder", (0.10, 0.20), (0.0, 0.0, -0.086), ZERO, "wam_dark"),
        ("box", (0.18, 0.05, 0.25), (0.0, 0.15, -0.05), ZERO, "wam_light"),
        ("box", (0.18, 0.05, 0.25), (0.0, -0.15, -0.05), ZERO, "wam_light"),
    ],
    "link2": [  # shoulder pitch hub on the J2 axis
        ("cylinder", (0.06, 0.25), ZERO, ZERO, "wam_dark"),
    ],
    "link3": [  # upper arm tube along z, elbow boss on the J4 axis
        ("cylinder", (0.047, 0.49), (0.0, 0.0, 0.305), ZERO, "wam_light"),
        ("cylinder", (0.045, 0.10), (A3, 0.0, D3), R90, "wam_dark"),
        ("box", (0.06, 0.09, 0.09), (A3 / 2.0, 0.0, D3 - 0.035), ZERO, "wam_light"),
    ],
    "link4": [  # elbow hub on J4, forearm tube along -y from (-a3, 0, 0)
        ("cylinder", (0.045, 0.09), ZERO, ZERO, "wam_dark"),
        ("box", (0.09, 0.06, 0.09), (-A3 / 2.0, -0.02, 0.0), ZERO, "wam_light"),
        ("cylinder", (0.045, 0.25), (-A3, -0.15, 0.0), R90, "wam_light"),
    ],
    "link5": [  # wrist yaw housing at the wrist centre
        ("cylinder", (0.043, 0.05), (0.0, 0.0, D5), ZERO, "wam_dark"),
    ],
    "link6": [  # wrist pitch
        ("sphere", (0.045,), ZERO, ZERO, "wam_dark"),
    ],
    "link7": [  # tool plate disk
        ("cylinder", (0.044, 0.017), (0.0, 0.0, 0.0565), ZERO, "wam_metal"),
    ],
    # racket frame: origin at the blade centre, z = face normal (= link7 +x),
    # y = back along J7 toward the wrist.
    "racket": [
        # blade radius 0.076 [OP constants.h racket_radius]; 6 mm red + 6 mm black [SL drawing]
        ("cylinder", (0.076, 0.006), (0.0, 0.0, 0.003), ZERO, "racket_red"),
        ("cylinder", (0.076, 0.006), (0.0, 0.0, -0.003), ZERO, "racket_black"),
        # metal bar from the tool plate (0.065 beyond the wrist) to the blade rim
        # (0.30 - 0.076 = 0.224): assumption, facts §5.
        ("cylinder", (0.01, 0.235 - 0.076), (0.0, (0.235 + 0.076) / 2.0, 0.0), R90, "wam_metal"),
        # short strut from the bar to the ball holder (assumption, display only)
        ("cylinder", (0.005, 0.03), (0.0, HOLDER_IN_RACKET[1], 0.015), ZERO, "wam_metal"),
    ],
    "holder": [  # ball cup, r ~0.02 (facts §5)
        ("sphere", (0.02,), ZERO, ZERO, "holder"),
    ],
}

# --------------------------------------------------------------------------
# Collision geometry (the export's collision and workspace check,
# app/export/collision.py): the same primitive shapes as the look, with the
# racket blade as one 12 mm disc (red + black face) and the display-only
# holder strut left out, and the forearm tube ending 3 cm short of the wrist
# sphere (drawn, the two overlap; the real forearm ends in the wrist housing,
# which link5/link6 model). (kind, size, xyz, rpy) as in VISUALS.
# --------------------------------------------------------------------------
COLLISIONS: dict[str, list[tuple]] = {
    link: [v[:4] for v in visuals] for link, visuals in VISUALS.items() if link not in ("racket", "link4")
}
COLLISIONS["link4"] = [v[:4] for v in VISUALS["link4"][:2]] + [
    ("cylinder", (0.045, 0.20), (-A3, -0.125, 0.0), R90),  # forearm tube, y -0.025 .. -0.225
]
COLLISIONS["racket"] = [
    ("cylinder", (0.076, 0.012), ZERO, ZERO),  # blade, both faces
    VISUALS["racket"][2][:4],  # bar from the tool plate to the blade
]

#: Fixed frames after link7: (joint name, parent, child, xyz, rpy).  [facts §1 recipe, §6]
FIXED_FRAMES = [
    ("tool_plate_joint", "link7", "tool_plate", (0.0, 0.0, D7), ZERO),
    ("eff_joint", "link7", "eff", (0.0, 0.0, EFF_FROM_WRIST), (0.0, 0.0, -HALF_PI)),
    ("racket_joint", "eff", "racket", ZERO, (-HALF_PI, 0.0, 0.0)),
    ("holder_joint", "racket", "holder", HOLDER_IN_RACKET, ZERO),
]

#: Named frames for users of the registry.
FRAMES = {
    "shoulder": "link1",
    "elbow": "link4",
    "wrist": "link7",
    "tool_plate": "tool_plate",
    "eff": "eff",
    "racket": "racket",
    "holder": "holder",
}
TRACE_FRAME = "racket"  # racket centre (= SL end effector)

SOURCES = {
    "M": "Barrett, WAM Arm User's Manual D1001 v.AH.00 (2008): Table 5 (DH), Table 6 (joint ranges)",
    "LB": "BarrettTechnology/libbarrett config/wam7w.conf (DH, home; dynamics: link masses, centres of mass, inertias, 'inertial specifications Sept 2008')",
    "JHU": "jhu-lcsr/barrett_model components.urdf.xacro @b58cf4c (base height 0.346); sw_meshes extents (measured only)",
    "LSDP": "okankoc/LSDP @4f71df6: barrett_wam_kinematics.py, racket_calc.py, process_movement.py",
    "TG": "RobotLearning/traj-gen-and-tracking @b047f48: initializeWAM.m, loadNominalBarrettValues.m, BarrettWAM.m",
    "OP": "RobotLearning/optimpoly @d23e13c: Limits.cfg, include/optim/{optim,constants,table}.h",
}


def _fmt(values: tuple[float, ...] | list[float]) -> str:
    """Format floats for URDF attributes: repr precision, no '-0'."""
    return " ".join(repr(float(v) + 0.0) for v in values)


def _origin(parent: ET.Element, xyz: tuple, rpy: tuple) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))


def _geometry(parent: ET.Element, kind: str, size: tuple, link: str) -> None:
    geometry = ET.SubElement(parent, "geometry")
    if kind == "box":
        ET.SubElement(geometry, "box", size=_fmt(size))
    elif kind == "cylinder":
        ET.SubElement(geometry, "cylinder", radius=repr(size[0]), length=repr(size[1]))
    elif kind == "sphere":
        ET.SubElement(geometry, "sphere", radius=repr(size[0]))
    else:  # pragma: no cover - build-time guard
        raise ValueError(f"unknown primitive {kind!r} on link {link}")


def _inertial(index: int) -> tuple[float, tuple[float, ...], tuple[float, ...]]:
    """Link ``index`` (0-based)'s mass, COM and inertia in its URDF link frame.

    libbarrett gives them in DH frame i = URDF link i moved by (a, 0, d) and
    turned by Rx(alpha); here com' = p + R com and I' = R I R^T.

    Returns
    -------
    mass : float, kg
    com : (3,) m
    inertia : (6,) kg m^2, ixx ixy ixz iyy iyz izz about the COM
    """
    mass, com, (ixx, ixy, ixz, iyy, iyz, izz) = INERTIALS[index]
    d, a, alpha = DH_LINKS[index]
    c, s = math.cos(alpha), math.sin(alpha)
    rot = ((1.0, 0.0, 0.0), (0.0, c, -s), (0.0, s, c))
    tensor = ((ixx, ixy, ixz), (ixy, iyy, iyz), (ixz, iyz, izz))
    offset = (a, 0.0, d)
    com_link = tuple(offset[r] + sum(rot[r][k] * com[k] for k in range(3)) for r in range(3))
    ri = [[sum(rot[r][k] * tensor[k][m] for k in range(3)) for m in range(3)] for r in range(3)]
    out = [[sum(ri[r][k] * rot[m][k] for k in range(3)) for m in range(3)] for r in range(3)]
    clean = [[round(v, 12) + 0.0 for v in row] for row in out]
    return mass, tuple(round(v, 12) + 0.0 for v in com_link), (
        clean[0][0], clean[0][1], clean[0][2], clean[1][1], clean[1][2], clean[2][2])


def _link(robot: ET.Element, name: str) -> None:
    link = ET.SubElement(robot, "link", name=name)
    if name.startswith("link") and name[4:].isdigit():
        mass, com, (ixx, ixy, ixz, iyy, iyz, izz) = _inertial(int(name[4:]) - 1)
        inertial = ET.SubElement(link, "inertial")
        _origin(inertial, com, ZERO)
        ET.SubElement(inertial, "mass", value=repr(mass))
        ET.SubElement(inertial, "inertia", ixx=repr(ixx), ixy=repr(ixy), ixz=repr(ixz),
                      iyy=repr(iyy), iyz=repr(iyz), izz=repr(izz))
    for kind, size, xyz, rpy, material in VISUALS.get(name, []):
        visual = ET.SubElement(link, "visual")
        _origin(visual, xyz, rpy)
        _geometry(visual, kind, size, name)
        ET.SubElement(visual, "material", name=material)
    for kind, size, xyz, rpy in COLLISIONS.get(name, []):
        collision = ET.SubElement(link, "collision")
        _origin(collision, xyz, rpy)
        _geometry(collision, kind, size, name)


def build_urdf(mount: str) -> str:
    """Return the URDF text of the WAM on the given mount ("lab" or "upright")."""
    robot = ET.Element("robot", name=f"wam7_{mount}")
    robot.append(
        ET.Comment(
            " Generated by robots/wam7/build.py from shared/robots-facts/barrett-wam.md;"
            " do not edit by hand. Sources: robots/wam7/README.md. "
        )
    )
    for name, rgba in MATERIALS.items():
        material = ET.SubElement(robot, "material", name=name)
        ET.SubElement(material, "color", rgba=_fmt(rgba))

    links = ["world", "base"] + [f"link{i}" for i in range(1, 8)]
    links += [child for _, _, child, _, _ in FIXED_FRAMES]
    for name in links:
        _link(robot, name)

    xyz, rpy = MOUNTS[mount]
    joint = ET.SubElement(robot, "joint", name="mount", type="fixed")
    _origin(joint, xyz, rpy)
    ET.SubElement(joint, "parent", link="world")
    ET.SubElement(joint, "child", link="base")

    parents = ["base"] + [f"link{i}" for i in range(1, 7)]
    for i, ((name, _sl, _desc), (xyz, rpy), (lo, hi)) in enumerate(
        zip(JOINTS, JOINT_ORIGINS, MANUAL_LIMITS, strict=True)
    ):
        joint = ET.SubElement(robot, "joint", name=name, type="revolute")
        _origin(joint, xyz, rpy)
        ET.SubElement(joint, "parent", link=parents[i])
        ET.SubElement(joint, "child", link=f"link{i + 1}")
        ET.SubElement(joint, "axis", xyz="0.0 0.0 1.0")
        ET.SubElement(
            joint,
            "limit",
            lower=repr(lo),
            upper=repr(hi),
            effort=repr(EFFORT_LIMITS[i]),
            velocity=repr(VELOCITY_LIMIT),
        )

    for name, parent, child, xyz, rpy in FIXED_FRAMES:
        joint = ET.SubElement(robot, "joint", name=name, type="fixed")
        _origin(joint, xyz, rpy)
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=child)

    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def build_metadata() -> dict:
    """Return the registry metadata (robot.json) for the WAM."""
    return {
        "name": "wam7",
        "description": "Barrett WAM 7-DoF with a table-tennis racket and ball holder",
        "urdf": {mount: f"wam7_{mount}.urdf" for mount in MOUNTS},
        "default_mount": "lab",
        "joint_names": [name for name, _, _ in JOINTS],
        "aliases": {
            **{sl: name for name, sl, _ in JOINTS},
            **{f"J{i + 1}": name for i, (name, _, _) in enumerate(JOINTS)},
        },
        "joint_descriptions": {name: desc for name, _, desc in JOINTS},
        "home": POSTURES[HOME],
        "home_name": HOME,
        "postures": POSTURES,
        "lower": [lo for lo, _ in MANUAL_LIMITS],
        "upper": [hi for _, hi in MANUAL_LIMITS],
        "limits_source": "M Table 6 (Barrett WAM manual, mechanical joint ranges)",
        "lab_limits": {
            "lower": [lo for lo, _ in LAB_LIMITS],
            "upper": [hi for _, hi in LAB_LIMITS],
            "slack": LAB_LIMIT_SLACK,
            "source": "OP Limits.cfg, TG initializeWAM.m (table-tennis lab, SL)",
        },
        "velocity_limits": [VELOCITY_LIMIT] * 7,
        "acceleration_limits": [ACCELERATION_LIMIT] * 7,
        "dynamics_limits_source": "lab planner bounds, OP include/optim/optim.h; TG",
        "effort_limits": EFFORT_LIMITS,
        "effort_limits_source": "lab torque limits, TG CON.u.max",
        "pd_gains": PD_GAINS,
        "inertial_source": "LB dynamics (link masses, COMs, inertia tensors of links 1-7); racket and tool not included",
        "trace_frame": TRACE_FRAME,
        "frames": FRAMES,
        "mounts": {
            "lab": "hanging, SL world frame (origin at the mounting face, z up, table toward -y)",
            "upright": "standing on the mounting face, z along J1",
        },
        # the table-tennis lab (table, mount plate, floor) belongs to the lab mount only
        "scenes": {"lab": "table-tennis lab"},
        "end_effector": "racket",
        "sources": SOURCES,
    }


def main() -> None:
    """Write the URDFs and robot.json next to this script."""
    for mount in MOUNTS:
        path = HERE / f"wam7_{mount}.urdf"
        path.write_text(build_urdf(mount), encoding="utf-8")
        print(f"wrote {path.relative_to(HERE.parents[1])}")
    meta = HERE / "robot.json"
    meta.write_text(json.dumps(build_metadata(), indent=1) + "\n", encoding="utf-8")
    print(f"wrote {meta.relative_to(HERE.parents[1])}")


if __name__ == "__main__":
    main()
