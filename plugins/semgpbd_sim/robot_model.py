"""Robot models for the pybullet sim: a pybullet_data arm with a WSG50 on its flange, as one
multibody.

The gripper is part of the arm's multibody (not a second body held by a constraint), so the
arm's inverse dynamics, Jacobian and gravity compensation include its mass exactly: a
constraint-attached gripper would be an uncompensated payload and the arm would sag under
gravity compensation.

The WSG50-110 is modelled with exact boxes (collision shapes, no meshes): a 146 x 52 x 72 mm
body of 1.2 kg and two 12 mm-thick fingers on prismatic joints, 0-55 mm each, so the opening
between the pads is 0-110 mm (the real gripper's stroke). The fingertip grasp centre (the
default TCP) is 117 mm from the flange along the tool axis, 15 mm above the finger tips.

The arm URDF is read from pybullet_data, its mesh paths made absolute and its visual
elements dropped (the sim runs headless); for the Panda, the Franka hand is replaced by the
WSG50 (seed 001 mounts a Schunk gripper on its Panda). The assembled URDF is written to a
temporary directory that the caller owns.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass

__all__ = ["ArmModel", "ARM_MODELS", "WSG50", "build_urdf"]


@dataclass(frozen=True)
class WsgGeometry:
    """Dimensions of the simulated WSG50-110 (m, kg, N)."""

    body_size: tuple[float, float, float] = (0.146, 0.052, 0.072)
    body_mass: float = 1.2
    finger_size: tuple[float, float, float] = (0.012, 0.020, 0.060)  # x: thickness, z: length
    finger_mass: float = 0.05
    stroke_per_finger: float = 0.055      # each finger, so 0.110 m between the pads
    max_force: float = 80.0               # N (WSG50: 80 N grip force)
    max_speed: float = 0.42               # m/s between the pads (WSG50: 420 mm/s)
    grasp_centre_z: float = 0.117         # m from the flange along the tool axis

    @property
    def finger_root_z(self) -> float:
        return self.body_size[2]

    @property
    def finger_tip_z(self) -> float:
        return self.body_size[2] + self.finger_size[2]


WSG50 = WsgGeometry()


@dataclass(frozen=True)
class ArmModel:
    """One arm of pybullet_data: where its URDF is, which link carries the flange, where the
    flange is on that link, and the joints' neutral posture."""

    name: str
    urdf: str                       # relative to pybullet_data
    flange_link: str                # link the gripper is mounted on
    flange_xyz: tuple[float, float, float]
    flange_rpy: tuple[float, float, float]
    drop_links: tuple[str, ...]     # links removed (the original hand)
    start_q: tuple[float, ...]      # TCP at the wiring scene's start S, tool pointing down
    inertia_from_file: bool         # the iiwa's URDF inertias are plausible, the Panda's are 0.1


ARM_MODELS: dict[str, ArmModel] = {
    "iiwa": ArmModel(
        name="iiwa", urdf="kuka_iiwa/model.urdf", flange_link="lbr_iiwa_link_7",
        # the iiwa 7 R800 media flange is 126 mm from the J6 axis, link 7's frame is 81 mm
        flange_xyz=(0.0, 0.0, 0.045), flange_rpy=(0.0, 0.0, 0.0), drop_links=(),
        start_q=(0.5891, 0.5316, -0.0015, -1.6489, 0.0009, 0.9611, 0.5873), inertia_from_file=True),
    "panda": ArmModel(
        name="panda", urdf="franka_panda/panda.urdf", flange_link="panda_link7",
        flange_xyz=(0.0, 0.0, 0.107), flange_rpy=(0.0, 0.0, 3 * math.pi / 4),
        drop_links=("panda_link8", "panda_hand", "panda_leftfinger", "panda_rightfinger",
                    "panda_grasptarget"),
        start_q=(0.5940, 0.0523, -0.0061, -2.1785, 0.0004, 2.2308, 1.3731), inertia_from_file=False),
}


def _box_inertia(m: float, size: tuple[float, float, float]) -> dict[str, str]:
    x, y, z = size
    return {"ixx": f"{m * (y * y + z * z) / 12:.6g}", "iyy": f"{m * (x * x + z * z) / 12:.6g}",
            "izz": f"{m * (x * x + y * y) / 12:.6g}", "ixy": "0", "ixz": "0", "iyz": "0"}


def _xyz(v) -> str:
    return " ".join(f"{float(c):.6g}" for c in v)


def _box_link(name: str, mass: float, size, centre) -> ET.Element:
    link = ET.Element("link", name=name)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_xyz(centre), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=f"{mass:.6g}")
    ET.SubElement(inertial, "inertia", _box_inertia(mass, size))
    for tag in ("collision",):
        el = ET.SubElement(link, tag)
        ET.SubElement(el, "origin", xyz=_xyz(centre), rpy="0 0 0")
        geo = ET.SubElement(el, "geometry")
        ET.SubElement(geo, "box", size=_xyz(size))
    return link


def _wsg_elements(parent: str, xyz, rpy, g: WsgGeometry) -> list[ET.Element]:
    out: list[ET.Element] = []
    mount = ET.Element("joint", name="wsg_mount", type="fixed")
    ET.SubElement(mount, "parent", link=parent)
    ET.SubElement(mount, "child", link="wsg_base")
    ET.SubElement(mount, "origin", xyz=_xyz(xyz), rpy=_xyz(rpy))
    out.append(mount)
    bx, by, bz = g.body_size
    out.append(_box_link("wsg_base", g.body_mass, g.body_size, (0.0, 0.0, bz / 2)))
    fx, fy, fz = g.finger_size
    for side, sign in (("left", 1.0), ("right", -1.0)):
        joint = ET.Element("joint", name=f"wsg_finger_{side}", type="prismatic")
        ET.SubElement(joint, "parent", link="wsg_base")
        ET.SubElement(joint, "child", link=f"wsg_finger_{side}")
        ET.SubElement(joint, "origin", xyz=_xyz((0.0, 0.0, g.finger_root_z)), rpy="0 0 0")
        # q = the pad's distance from the centre: positive q opens this finger
        ET.SubElement(joint, "axis", xyz=_xyz((sign, 0.0, 0.0)))
        ET.SubElement(joint, "limit", lower="0", upper=f"{g.stroke_per_finger:.6g}",
                      effort=f"{g.max_force:.6g}", velocity=f"{g.max_speed:.6g}")
        out.append(joint)
        # the pad's inner face is at the joint origin, the finger extends outwards
        out.append(_box_link(f"wsg_finger_{side}", g.finger_mass, g.finger_size,
                             (sign * fx / 2, 0.0, fz / 2)))
    return out


def build_urdf(model: ArmModel, data_path: str, out_dir: str, g: WsgGeometry = WSG50) -> str:
    """Write ``model`` + WSG50 as one URDF into ``out_dir``; return its path."""
    src = os.path.join(data_path, model.urdf)
    base = os.path.dirname(src)
    tree = ET.parse(src)
    robot = tree.getroot()
    for link in list(robot.findall("link")):
        if link.get("name") in model.drop_links:
            robot.remove(link)
            continue
        for visual in link.findall("visual"):
            link.remove(visual)
    for joint in list(robot.findall("joint")):
        if joint.find("child").get("link") in model.drop_links:
            robot.remove(joint)
    for mesh in robot.iter("mesh"):
        fn = mesh.get("filename", "")
        if fn.startswith("package://"):
            fn = fn[len("package://"):]
        if not os.path.isabs(fn):
            mesh.set("filename", os.path.join(base, fn))
    for el in _wsg_elements(model.flange_link, model.flange_xyz, model.flange_rpy, g):
        robot.append(el)
    path = os.path.join(out_dir, f"{model.name}_wsg50.urdf")
    tree.write(path, encoding="utf-8", xml_declaration=True)
    return path
