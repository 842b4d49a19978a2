#!/usr/bin/env python3
"""Writes the project's own robot descriptions into models/.

The numbers (lengths, masses, inertias, limits, gear ratios) are REEM-C's public facts (PAL's
published robot description and datasheet figures, written out in this script); no file of
PAL's is used. All link frames
of the humanoid are parallel to the pelvis at q = 0, so every joint axis is a unit x, y or z
vector and the model reads like the kinematics table.

    python scripts/generate_models.py           # rewrite models/*/*.urdf
    python scripts/generate_models.py --check   # exit 1 if the committed files are stale

Edit this script, not the URDF files; `tests/test_models.py` checks that they agree.
"""

from __future__ import annotations

import argparse
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MODELS = Path(__file__).resolve().parent.parent / "models"
TOTAL_MASS_KG = 86.0  # the paper: "about 86 kg"


# --------------------------------------------------------------------------------------------
# Small rigid-body helpers.


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def inertia_matrix(ixx, iyy, izz, ixy=0.0, ixz=0.0, iyz=0.0) -> np.ndarray:
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def box_inertia(mass: float, size) -> np.ndarray:
    x, y, z = size
    return mass / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])


def combine(parts):
    """Mass, CoM and rotational inertia about the CoM of rigidly joined (m, c, I_c) parts."""
    m = sum(p[0] for p in parts)
    c = sum(p[0] * np.asarray(p[1]) for p in parts) / m
    inertia = np.zeros((3, 3))
    for mi, ci, Ii in parts:
        d = np.asarray(ci) - c
        inertia += Ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    return m, c, inertia


MIRROR_Y = np.diag([1.0, -1.0, 1.0])


@dataclass
class Link:
    name: str
    mass: float
    com: np.ndarray  # in the link frame (parallel to the pelvis at q = 0)
    inertia: np.ndarray  # about the CoM, link axes
    visual: str = ""
    collision: str = ""


# --------------------------------------------------------------------------------------------
# REEM-C-class humanoid.

# Link-frame inertial data of the left leg (facts sec. 4) and the rotation of each link frame
# relative to the pelvis at q = 0 (facts sec. 3: rpy of the joint origins, accumulated).
_R_LEG = {
    1: np.eye(3),
    2: rot_y(np.pi / 2),
    3: rot_y(np.pi / 2) @ rot_x(-np.pi / 2),
    4: rot_y(np.pi / 2) @ rot_x(-np.pi / 2),
    5: rot_y(np.pi / 2) @ rot_x(-np.pi / 2),
    6: rot_y(np.pi / 2),
}
_LEFT_LEG_LINK_FRAME = {
    # k: (mass, com, ixx, ixy, ixz, iyy, iyz, izz)
    1: (1.02901, (-0.02571, 0, 0.02557), 0.0013219, 1.5e-8, 0.00040022, 0.0018529, 5.1e-7, 0.00084231),
    2: (0.69621, (0.00057, 0.00881, -0.01125), 0.00084165, -2.687e-6, 6.672e-6, 0.00039795, 2.669e-5, 0.00084197),
    3: (3.97852, (0.14784, -0.01646, 0.01793), 0.0050789, -0.00034076, -0.0022595, 0.028501, 3.048e-5, 0.026324),
    4: (2.86055, (0.14618, -0.0022, 0.02189), 0.0036101, 0.00012218, 0.0016021, 0.024706, 8.130e-5, 0.022723),
    5: (0.68213, (-0.00028, 0.01119, 0.00859), 0.00082035, 4.85e-7, 2.263e-6, 0.00082074, -2.892e-5, 0.00037614),
    6: (2.00843, (0.06111, 0.00336, -0.00497), 0.0036650, 0.00020479, 0.0011244, 0.0053262, 0.00012134, 0.0035309),
}

# Joint k of a leg: (axis in pelvis axes, origin of the joint in the parent link frame,
# left limits deg, right limits deg, velocity limit rad/s, effort limit N m, gear ratio,
# joint N m per motor A). Leg v0 limits; gear ratios follow the (TALOS-consistent) left leg.
_HIP_Z = -0.14353
_LEG_JOINTS = {
    1: ("0 0 1", (0.0, 0.075, _HIP_Z), (-45, 30), (-30, 45), 2.35, 42.7, 150, 14.70),
    2: ("1 0 0", (0.0, 0.0, 0.0), (-15, 30), (-30, 15), 2.27, 64.0, 101, 10.41),
    3: ("0 1 0", (0.0, 0.0, 0.0), (-100, 45), (-100, 45), 3.64, 55.7, 100, 10.31),
    4: ("0 1 0", (0.0, 0.0, -0.300), (0, 150), (0, 150), 3.225, 138.3, 144, 9.36),
    5: ("0 1 0", (0.0, 0.0, -0.300), (-75, 45), (-75, 45), 2.44, 80.9, 100, 10.31),
    6: ("1 0 0", (0.0, 0.0, 0.0), (-30, 15), (-15, 30), 2.27, 64.0, 101, 10.71),
}
_ANKLE_TO_SOLE = 0.117
_ROTOR_INERTIA = 1.0e-5  # kg m^2 at the motor (REEM-C's nominal value); reflected: N^2 times this

# Upper body (torso, arms, head, hands) lumped into the pelvis, facts sec. 5, arms hanging.
_UPPER_MASS = 46.113
_UPPER_COM = (-0.0041, -0.0013, 0.1928)
_UPPER_I = inertia_matrix(3.0492, 2.1713, 1.1275, 0.0010, -0.0460, -0.0113)
# The public description is ~17 kg lighter than the robot (covers, batteries, cabling). We add
# the difference as a uniform box in the pelvis and lower torso (our choice: no source says).
_EXTRA_COM = (-0.02, 0.0, 0.10)
_EXTRA_SIZE = (0.25, 0.30, 0.30)

# Sole: 0.21 x 0.14 m, facts sec. 6; contact points at the corners, left foot (right: mirror y).
_SOLE_X = (-0.08, 0.13)
_SOLE_Y_LEFT = (-0.06, 0.08)
_CONTACT_SPHERE_RADIUS = 0.001


def _leg_links(side: str) -> list[Link]:
    links = []
    for k, (m, com, ixx, ixy, ixz, iyy, iyz, izz) in _LEFT_LEG_LINK_FRAME.items():
        R = _R_LEG[k]
        c = R @ np.array(com)
        inertia = R @ inertia_matrix(ixx, iyy, izz, ixy, ixz, iyz) @ R.T
        if side == "right":
            c = MIRROR_Y @ c
            inertia = MIRROR_Y @ inertia @ MIRROR_Y
        links.append(Link(f"leg_{side}_{k}_link", m, c, inertia))
    return links


def leg_mass() -> float:
    return sum(v[0] for v in _LEFT_LEG_LINK_FRAME.values())


def pelvis_inertial():
    extra = TOTAL_MASS_KG - _UPPER_MASS - 2 * leg_mass()
    return combine(
        [
            (_UPPER_MASS, _UPPER_COM, _UPPER_I),
            (extra, _EXTRA_COM, box_inertia(extra, _EXTRA_SIZE)),
        ]
    )


def _fmt(v) -> str:
    return " ".join(f"{x:.9g}" for x in v)


def _inertial_xml(link: Link) -> str:
    I = link.inertia
    return (
        f'    <inertial>\n      <origin xyz="{_fmt(link.com)}" rpy="0 0 0"/>\n'
        f'      <mass value="{link.mass:.9g}"/>\n'
        f'      <inertia ixx="{I[0, 0]:.9g}" ixy="{I[0, 1]:.9g}" ixz="{I[0, 2]:.9g}" '
        f'iyy="{I[1, 1]:.9g}" iyz="{I[1, 2]:.9g}" izz="{I[2, 2]:.9g}"/>\n    </inertial>\n'
    )


#: The colours of the visuals: one named URDF material each, defined once at the top of the
#: robot and referenced by name in the links (urdfdom, i.e. ROS and Pinocchio, rejects a
#: ``<material>`` without a name and drops the visual).
MATERIALS = {
    "light_grey": "0.75 0.75 0.78 1",  # limbs (default)
    "torso_blue_grey": "0.55 0.6 0.7 1",
    "head_white": "0.85 0.85 0.88 1",
    "joint_grey": "0.4 0.4 0.45 1",
    "sole_dark_grey": "0.3 0.3 0.33 1",
}


def _materials_xml(names) -> str:
    """The robot-level definitions of the materials ``names`` (in `MATERIALS` order)."""
    return "".join(
        f'  <material name="{name}"><color rgba="{rgba}"/></material>\n'
        for name, rgba in MATERIALS.items() if name in names
    )


def _visual(shape: str, xyz=(0, 0, 0), rpy=(0, 0, 0), material="light_grey") -> str:
    if material not in MATERIALS:
        raise KeyError(f"material {material!r} is not in MATERIALS")
    return (
        f'    <visual>\n      <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>\n'
        f"      <geometry>{shape}</geometry>\n"
        f'      <material name="{material}"/>\n    </visual>\n'
    )


def _used_materials(parts) -> set[str]:
    return set(re.findall(r'<material name="([^"]+)"/>', "".join(parts)))


def _link_xml(link: Link) -> str:
    body = _inertial_xml(link) if link.mass > 0 else ""
    return f'  <link name="{link.name}">\n{body}{link.visual}{link.collision}  </link>\n'


def _joint_xml(name, jtype, parent, child, xyz, axis=None, limits=None) -> str:
    s = f'  <joint name="{name}" type="{jtype}">\n'
    s += f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
    s += f'    <origin xyz="{_fmt(xyz)}" rpy="0 0 0"/>\n'
    if axis:
        s += f'    <axis xyz="{axis}"/>\n'
    if limits:
        lo, hi, vel, eff = limits
        s += f'    <limit lower="{lo:.6f}" upper="{hi:.6f}" velocity="{vel:g}" effort="{eff:g}"/>\n'
    return s + "  </joint>\n"


def _transmission_xml(joint: str, gear_ratio: float, rotor_inertia: float) -> str:
    return (
        f'  <transmission name="{joint}_trans">\n'
        "    <type>transmission_interface/SimpleTransmission</type>\n"
        f'    <joint name="{joint}"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>\n'
        f'    <actuator name="{joint}_motor">\n'
        f'      <drake:rotor_inertia value="{rotor_inertia:g}"/>\n'
        f'      <drake:gear_ratio value="{gear_ratio:g}"/>\n'
        "    </actuator>\n  </transmission>\n"
    )


def _contact_collisions(side: str) -> str:
    """Four small spheres whose lowest points lie in the sole plane (z = 0 of the sole frame)."""
    ys = _SOLE_Y_LEFT if side == "left" else tuple(sorted(-y for y in _SOLE_Y_LEFT))
    r = _CONTACT_SPHERE_RADIUS
    out = ""
    for x in (_SOLE_X[1], _SOLE_X[0]):
        for y in (ys[1], ys[0]):
            out += (
                f'    <collision name="{side}_sole_contact_{"front" if x > 0 else "back"}_'
                f'{"outer" if (y > 0) == (side == "left") else "inner"}">\n'
                f'      <origin xyz="{_fmt((x, y, r))}" rpy="0 0 0"/>\n'
                f'      <geometry><sphere radius="{r:g}"/></geometry>\n'
                "      <drake:proximity_properties>\n"
                '        <drake:mu_dynamic value="1.0"/>\n'
                '        <drake:mu_static value="1.0"/>\n'
                '        <drake:point_contact_stiffness value="1.0e6"/>\n'
                '        <drake:relaxation_time value="0.002"/>\n'
                '        <drake:hunt_crossley_dissipation value="20.0"/>\n'
                "      </drake:proximity_properties>\n"
                "    </collision>\n"
            )
    return out


def humanoid_urdf() -> str:
    m, c, inertia = pelvis_inertial()
    pelvis = Link("base_link", m, c, inertia)
    pelvis.visual = _visual('<box size="0.20 0.30 0.18"/>', (0, 0, 0.0)) + _visual(
        '<box size="0.24 0.36 0.42"/>', (-0.01, 0, 0.33), material="torso_blue_grey"
    ) + _visual('<sphere radius="0.11"/>', (0.02, 0, 0.68), material="head_white")
    parts = [_link_xml(pelvis)]
    joints = []
    transmissions = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        links = _leg_links(side)
        parent = "base_link"
        for k, link in enumerate(links, start=1):
            axis, origin, lim_l, lim_r, vel, eff, ratio, _ = _LEG_JOINTS[k]
            lo, hi = np.deg2rad(lim_l if side == "left" else lim_r)
            xyz = (origin[0], sign * origin[1], origin[2])
            if k in (3, 4):  # thigh and shank: a cylinder along the segment
                link.visual = _visual('<cylinder radius="0.045" length="0.30"/>', (0, 0, -0.15))
            elif k == 6:  # foot block above the sole, box 0.21 x 0.14 (facts sec. 6)
                ys = _SOLE_Y_LEFT if side == "left" else (-_SOLE_Y_LEFT[1], -_SOLE_Y_LEFT[0])
                centre = (sum(_SOLE_X) / 2, sum(ys) / 2, -_ANKLE_TO_SOLE + 0.017)
                link.visual = _visual(
                    f'<box size="{_SOLE_X[1] - _SOLE_X[0]:g} {ys[1] - ys[0]:g} 0.03"/>', centre,
                    material="sole_dark_grey",
                )
            else:
                link.visual = _visual('<sphere radius="0.04"/>', material="joint_grey")
            parts.append(_link_xml(link))
            joint = f"leg_{side}_{k}_joint"
            joints.append(_joint_xml(joint, "revolute", parent, link.name, xyz, axis, (lo, hi, vel, eff)))
            transmissions.append(_transmission_xml(joint, ratio, _ROTOR_INERTIA))
            parent = link.name
        sole = Link(f"{side}_sole_link", 0.0, np.zeros(3), np.zeros((3, 3)))
        sole.collision = _contact_collisions(side)
        parts.append(_link_xml(sole))
        joints.append(
            _joint_xml(f"{side}_sole_joint", "fixed", parent, sole.name, (0, 0, -_ANKLE_TO_SOLE))
        )
    # IMU: on the pelvis origin, rotated by pi about x (z down, y right), facts sec. 7.
    parts.append('  <link name="imu_link"/>\n')
    joints.append(
        '  <joint name="imu_joint" type="fixed">\n    <parent link="base_link"/>\n'
        '    <child link="imu_link"/>\n    <origin xyz="0 0 0" rpy="3.14159265358979 0 0"/>\n'
        "  </joint>\n"
    )
    header = (
        '<?xml version="1.0"?>\n'
        "<!-- GENERATED by scripts/generate_models.py: edit that script, not this file. -->\n"
        "<!-- A REEM-C-class humanoid: floating pelvis with the upper body lumped into it, 12 leg\n"
        "     joints with REEM-C's names, axes, limits and inertias, 86 kg in total. -->\n"
        '<robot name="reemc_c" xmlns:drake="http://drake.mit.edu">\n'
    )
    materials = _materials_xml(_used_materials(parts))
    return header + materials + "".join(parts) + "".join(joints) + "".join(transmissions) + "</robot>\n"


# --------------------------------------------------------------------------------------------
# 3-DoF test arm of Sec. IV-A: shoulder yaw (z), shoulder pitch (y), elbow pitch (y).

_ARM_LINKS = [
    # name, mass kg, com, (ixx, iyy, izz), visual
    ("arm_base_link", 0.0, (0, 0, 0), (0, 0, 0), '<cylinder radius="0.06" length="0.10"/>', (0, 0, 0.05)),
    ("arm_link_1", 1.5, (0, 0, 0.05), (0.004, 0.004, 0.002), '<cylinder radius="0.05" length="0.10"/>', (0, 0, 0.05)),
    ("arm_link_2", 2.0, (0.175, 0, 0), (0.002, 0.022, 0.022), '<box size="0.35 0.06 0.06"/>', (0.175, 0, 0)),
    ("arm_link_3", 1.2, (0.15, 0, 0), (0.001, 0.010, 0.010), '<box size="0.30 0.05 0.05"/>', (0.15, 0, 0)),
]
_ARM_JOINTS = [
    # name, parent, child, origin, axis, lower, upper, velocity rad/s, effort N m, gear ratio
    ("arm_joint_1", "arm_base_link", "arm_link_1", (0, 0, 0.10), "0 0 1", -2.9, 2.9, 3.0, 40.0, 100),
    ("arm_joint_2", "arm_link_1", "arm_link_2", (0, 0, 0.10), "0 1 0", -2.0, 2.0, 3.0, 60.0, 100),
    ("arm_joint_3", "arm_link_2", "arm_link_3", (0.35, 0, 0), "0 1 0", -2.6, 2.6, 3.0, 40.0, 100),
]


def arm_urdf() -> str:
    parts = []
    for name, m, com, diag, shape, vxyz in _ARM_LINKS:
        link = Link(name, m, np.array(com, float), np.diag(diag))
        link.visual = _visual(shape, vxyz)
        parts.append(_link_xml(link))
    parts.append('  <link name="arm_end_effector"/>\n')
    joints = []
    transmissions = []
    for name, parent, child, xyz, axis, lo, hi, vel, eff, ratio in _ARM_JOINTS:
        joints.append(_joint_xml(name, "revolute", parent, child, xyz, axis, (lo, hi, vel, eff)))
        transmissions.append(_transmission_xml(name, ratio, _ROTOR_INERTIA))
    joints.append(
        _joint_xml("arm_end_effector_joint", "fixed", "arm_link_3", "arm_end_effector", (0.30, 0, 0))
    )
    header = (
        '<?xml version="1.0"?>\n'
        "<!-- GENERATED by scripts/generate_models.py: edit that script, not this file. -->\n"
        "<!-- The 3-DoF test arm of Sec. IV-A: yaw, pitch, pitch; welded to the world by the loader. -->\n"
        '<robot name="arm3dof" xmlns:drake="http://drake.mit.edu">\n'
    )
    materials = _materials_xml(_used_materials(parts))
    return header + materials + "".join(parts) + "".join(joints) + "".join(transmissions) + "</robot>\n"


OUTPUTS = {
    MODELS / "reemc_c" / "reemc_c.urdf": humanoid_urdf,
    MODELS / "arm3dof" / "arm3dof.urdf": arm_urdf,
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check the files are current")
    args = parser.parse_args(argv)
    stale = []
    for path, make in OUTPUTS.items():
        text = make()
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(path)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            print(f"wrote {path}")
    if stale:
        print("stale (run scripts/generate_models.py):", *map(str, stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
