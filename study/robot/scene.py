"""One robot description loaded into both MuJoCo (physics) and Pinocchio (kinematics/dynamics).

The arm (Franka Panda or Kinova JACO2 from example-robot-data), a cup fixed in its hand, a
table and the participant's position; the immutable ``Scene`` every other arm module reads.

Conventions (shared by features, planner, control and the MuJoCo backend):
- world frame: z up, origin at the robot base, which stands on the table top
  (``table_height`` = 0 m); the participant stands at ``person_position``.
- joint angles ``q`` (dof,) in radians, in the URDF joint order. MuJoCo's ``qpos`` *is* this
  vector (all joints are hinges). Pinocchio stores a continuous (unlimited) joint as
  (cos, sin), so its configuration has ``pin_model.nq`` >= dof entries: convert with
  ``to_pin_q`` / ``from_pin_q``. Velocities and torques have dof entries everywhere.
- the hand frame is the cup frame: origin at the grasp point between the fingertips, its
  z-axis (``cup_axis``) along the cup's axis, pointing out of the cup's opening. The Panda
  holds the cup from the side (its axis across the approach direction), so the cup is
  upright when the gripper points sideways and the last joint tilts it.
- ``table_spheres``: spheres covering the collision geometry of every body that can reach
  the table (forearm, wrist, hand, fingers, cup), each fixed in a Pinocchio joint frame; the
  planner keeps them above the table top (``TableSpheres``).
"""

from __future__ import annotations

import copy
import functools
import importlib.metadata
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

TIMESTEP = 1e-3  # s; the control loop runs at 1 kHz
TABLE_HEIGHT = 0.0  # m; the robot base stands on the table top
# Table top: x from -0.35 to 1.05 m, y from -0.5 to 0.9 m; 0.75 m above the floor.
TABLE_CENTER_XY = (0.35, 0.2)
TABLE_HALF_SIZE = (0.7, 0.7, 0.375)
# where the participant stands, beside the table's -y edge (x, y matter; z = table top)
PERSON_POSITION = (0.65, -0.75, TABLE_HEIGHT)

# The cup: a 0.12 kg cylinder of radius 4 cm and height 10 cm, grasped 1 cm below its rim.
CUP_MASS = 0.12
CUP_RADIUS = 0.04
CUP_HEIGHT = 0.10
CUP_GRASP_BELOW_RIM = 0.01

_ROBOT_GEOM = {"contype": 2, "conaffinity": 1}  # the arm touches the world, not itself
_WORLD_GEOM = {"contype": 1, "conaffinity": 2}


@dataclass(frozen=True)
class _RobotSpec:
    """How one example-robot-data arm becomes a scene (private build recipe)."""

    name: str
    urdf: str  # path under example-robot-data/robots/
    mesh_dir: str | None  # collision STL folder, or None: replace meshes by capsules
    cup_parent: str  # link the cup is fixed to
    cup_xyz: tuple[float, float, float]  # grasp point in the cup_parent frame
    cup_rpy: tuple[float, float, float]  # cup frame (z = cup axis) in the cup_parent frame
    fixed_joints: dict[str, float]  # joint name -> fixed position (fingers)
    armature: float  # kg m^2 reflected rotor inertia per joint, in both engines
    damping: float  # N m s / rad viscous joint damping, in both engines
    home: tuple[float, ...]  # rad, cup upright in front of the robot
    # capsule radius (m) per link when meshes are replaced (mesh_dir None); others 1 cm
    capsule_radius: tuple[tuple[str, float], ...] = ()
    # this link and every body below it can reach the table: covered by ``TableSpheres``
    table_bodies_from: str = ""


_PANDA = _RobotSpec(
    name="panda",
    urdf="panda_description/urdf/panda.urdf",
    mesh_dir="panda_description/meshes/collision",
    cup_parent="panda_hand",
    # hand_tcp is 0.1034 m along the hand's z (between the fingertips). The cup is held from
    # the side, like the study's JACO2 held it: its axis is the hand's x, across the
    # approach direction and the fingers' closing direction (y). So the cup is upright when
    # the gripper points sideways, and the last joint (about the approach direction) turns
    # the cup's axis, as the JACO2's last joint did (the authors' cup axis is the x axis of
    # its last link): a twist of the hand rights the cup, and a push on the hand loads that
    # joint only with a torque about the approach direction.
    cup_xyz=(0.0, 0.0, 0.1034),
    cup_rpy=(0.0, np.pi / 2, 0.0),
    # fingers open 4 cm each: they hold the 8 cm cup
    fixed_joints={"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04},
    armature=0.1,
    damping=1.0,
    home=(-0.243, -0.008, -0.261, -2.291, 1.276, 1.25, -1.545),  # hand at (0.45, 0, 0.4)
    table_bodies_from="panda_link4",  # the elbow and everything after it
)

_JACO = _RobotSpec(
    name="jaco",
    urdf="kinova_description/robots/kinova.urdf",
    mesh_dir=None,
    cup_parent="j2s6s200_link_6",
    # the end-effector frame of the URDF is 0.16 m along link 6's -z (approach direction)
    cup_xyz=(0.0, 0.0, -0.16),
    cup_rpy=(0.0, 0.0, 0.0),
    fixed_joints={},
    armature=0.05,
    damping=0.5,
    home=(-1.571, 3.495, 1.773, 3.142, 1.722, 0.0),
    capsule_radius=(
        ("j2s6s200_link_base", 0.045), ("j2s6s200_link_1", 0.045), ("j2s6s200_link_2", 0.04),
        ("j2s6s200_link_3", 0.035), ("j2s6s200_link_4", 0.03), ("j2s6s200_link_5", 0.03),
        ("j2s6s200_link_6", 0.03),
    ),
    table_bodies_from="j2s6s200_link_3",  # the forearm and everything after it
)

ROBOTS: dict[str, _RobotSpec] = {"panda": _PANDA, "jaco": _JACO}
SPHERE_SPACING = 0.08  # m, at most this far apart along a body's longest extent


@dataclass(frozen=True)
class TableSpheres:
    """Spheres covering the bodies that can reach the table, for the planner's hinge.

    joint: (S,) Pinocchio joint id each sphere is fixed to; center: (S, 3) its centre in that
    joint's frame (m); radius: (S,) m, so that every collision vertex of ``body`` lies in a
    sphere (a sphere whose centre is ``radius`` above the table top does not touch it);
    body: (S,) MuJoCo/URDF body names.
    """

    joint: np.ndarray
    center: np.ndarray
    radius: np.ndarray
    body: tuple[str, ...]

    def __post_init__(self) -> None:
        for name in ("joint", "center", "radius"):
            array = np.array(getattr(self, name))
            array.setflags(write=False)
            object.__setattr__(self, name, array)


@dataclass(frozen=True)
class Scene:
    """Immutable description of the simulated study world (the mutable state lives in
    the arm's MjData and Pinocchio data, as MuJoCo and Pinocchio split them).

    urdf: the URDF text of both models; mesh_files: (filename as written in the URDF, local
    path) of every mesh it names; link_radii: (link, capsule radius in m) where MuJoCo has
    capsules instead of meshes.

    Create mutable workspaces with ``mujoco.MjData(scene.mj_model)`` and
    ``scene.pin_model.createData()``; never modify the models themselves.

    dof: number of actuated joints; joint_names: (dof,) URDF names, same order in both engines.
    hand_frame: Pinocchio frame id of the cup frame; hand_body / hand_site: MuJoCo body and
    site ids of the same frame; cup_axis: (3,) the cup's axis in the hand frame (z).
    q_lower, q_upper: (dof,) joint limits in rad (+-2 pi for continuous joints, which
    MuJoCo leaves unlimited); continuous: (dof,) bool; torque_limits (N m) and
    velocity_limits (rad/s): (dof,) absolute limits; damping (N m s/rad), armature
    (kg m^2): (dof,) as set in both engines; home: (dof,) a comfortable configuration with
    the cup upright; person_position: (3,) m; person_site: MuJoCo site id there;
    table_spheres: the collision spheres the planner keeps above the table (or None).
    """

    robot_name: str
    dof: int
    joint_names: tuple[str, ...]
    mj_model: mujoco.MjModel
    pin_model: pin.Model
    hand_frame: int
    hand_body: int
    hand_site: int
    cup_axis: np.ndarray
    table_height: float
    person_position: np.ndarray
    person_site: int
    q_lower: np.ndarray
    q_upper: np.ndarray
    continuous: np.ndarray
    torque_limits: np.ndarray
    velocity_limits: np.ndarray
    damping: np.ndarray
    armature: np.ndarray
    home: np.ndarray
    timestep: float = TIMESTEP
    table_spheres: TableSpheres | None = None
    # the URDF both engines were built from, the mesh files it names (filename in the URDF,
    # local path) and the capsule radius (m) MuJoCo gives links that have no mesh
    urdf: str = ""
    mesh_files: tuple[tuple[str, str], ...] = ()
    link_radii: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        for name in (
            "cup_axis", "person_position", "q_lower", "q_upper", "continuous",
            "torque_limits", "velocity_limits", "damping", "armature", "home",
        ):  # fmt: skip
            array = np.array(getattr(self, name))
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    @property
    def nq_pin(self) -> int:
        """Length of a Pinocchio configuration vector (dof + number of continuous joints)."""
        return int(self.pin_model.nq)


# ----------------------------------------------------------------------------------------
# q representations


def to_pin_q(scene: Scene, q: np.ndarray) -> np.ndarray:
    """Joint angles (..., dof) -> Pinocchio configurations (..., nq): (cos, sin) per
    continuous joint. For the Panda (no continuous joints) this is a copy."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != scene.dof:
        raise ValueError(f"expected {scene.dof} joint angles, got shape {q.shape}")
    if not scene.continuous.any():
        return q.copy()
    parts = []
    for j in range(scene.dof):
        if scene.continuous[j]:
            parts += [np.cos(q[..., j]), np.sin(q[..., j])]
        else:
            parts.append(q[..., j])
    return np.stack(parts, axis=-1)


def from_pin_q(scene: Scene, q_pin: np.ndarray) -> np.ndarray:
    """Pinocchio configurations (..., nq) -> joint angles (..., dof) in (-pi, pi] for
    continuous joints (the inverse of ``to_pin_q`` up to multiples of 2 pi)."""
    q_pin = np.asarray(q_pin, dtype=float)
    if q_pin.shape[-1] != scene.nq_pin:
        raise ValueError(f"expected {scene.nq_pin} Pinocchio coordinates, got {q_pin.shape}")
    out, k = [], 0
    for j in range(scene.dof):
        if scene.continuous[j]:
            out.append(np.arctan2(q_pin[..., k + 1], q_pin[..., k]))
            k += 2
        else:
            out.append(q_pin[..., k])
            k += 1
    return np.stack(out, axis=-1)


def hand_pose(scene: Scene, q: np.ndarray, pin_data: pin.Data | None = None):
    """Cup-frame pose at joint angles ``q`` (dof,): (position (3,), rotation (3, 3)) in the
    world frame, by Pinocchio forward kinematics."""
    data = scene.pin_model.createData() if pin_data is None else pin_data
    pin.framesForwardKinematics(scene.pin_model, data, to_pin_q(scene, q))
    placement = data.oMf[scene.hand_frame]
    return placement.translation.copy(), placement.rotation.copy()


# ----------------------------------------------------------------------------------------
# building


def cup_in_link(scene: Scene, link: str) -> pin.SE3:
    """Placement of the hand (cup) frame in the frame of ``link`` (a link of the hand the
    cup is fixed to, e.g. "panda_hand"): a constant, read from the Pinocchio model at home."""
    data = scene.pin_model.createData()
    pin.framesForwardKinematics(scene.pin_model, data, to_pin_q(scene, scene.home))
    return data.oMf[scene.pin_model.getFrameId(link)].actInv(data.oMf[scene.hand_frame])


def robots_dir() -> Path:
    """example-robot-data's ``robots`` folder, located from the installed package's files."""
    try:
        files = importlib.metadata.files("example-robot-data") or []
    except importlib.metadata.PackageNotFoundError as error:
        raise RuntimeError("the package example-robot-data is not installed") from error
    marker = "share/example-robot-data/robots/"
    for file in files:
        text = str(file).replace("\\", "/")
        if marker in text:
            located = Path(str(file.locate()))
            root = Path(str(located).replace("\\", "/").split(marker)[0]) / marker
            if root.is_dir():
                return root
    raise RuntimeError("example-robot-data is installed but has no robots/ folder")


@functools.cache
def _urdf_text(robot: str) -> str:
    """The robot's URDF with fingers fixed, a cup link added and visuals removed (cached)."""
    spec = ROBOTS[robot]
    tree = ET.parse(robots_dir() / spec.urdf)
    root = tree.getroot()
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
        if spec.mesh_dir is None:  # .dae meshes: MuJoCo cannot read them; capsules instead
            for collision in link.findall("collision"):
                link.remove(collision)
    for element in root.findall("transmission"):
        root.remove(element)
    for joint in root.findall("joint"):
        name = joint.get("name")
        if name in spec.fixed_joints:
            axis = np.array(joint.find("axis").get("xyz").split(), dtype=float)
            origin = joint.find("origin")
            xyz = np.array(origin.get("xyz").split(), dtype=float)
            xyz = xyz + spec.fixed_joints[name] * axis
            origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
            joint.set("type", "fixed")
            for child in list(joint):
                if child.tag not in ("parent", "child", "origin"):
                    joint.remove(child)
    # the cup: a solid cylinder hanging from the grasp point along the cup frame's -z
    center = -(CUP_HEIGHT / 2 - CUP_GRASP_BELOW_RIM)
    ixx = CUP_MASS * (3 * CUP_RADIUS**2 + CUP_HEIGHT**2) / 12
    izz = CUP_MASS * CUP_RADIUS**2 / 2
    cup = ET.SubElement(root, "link", name="cup")
    inertial = ET.SubElement(cup, "inertial")
    ET.SubElement(inertial, "origin", xyz=f"0 0 {center!r}", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(CUP_MASS))
    ET.SubElement(
        inertial, "inertia",
        ixx=repr(ixx), iyy=repr(ixx), izz=repr(izz), ixy="0", ixz="0", iyz="0",
    )  # fmt: skip
    collision = ET.SubElement(cup, "collision")
    ET.SubElement(collision, "origin", xyz=f"0 0 {center!r}", rpy="0 0 0")
    geometry = ET.SubElement(collision, "geometry")
    ET.SubElement(geometry, "cylinder", radius=repr(CUP_RADIUS), length=repr(CUP_HEIGHT))
    joint = ET.SubElement(root, "joint", name="cup_joint", type="fixed")
    ET.SubElement(joint, "parent", link=spec.cup_parent)
    ET.SubElement(joint, "child", link="cup")
    ET.SubElement(
        joint, "origin",
        xyz=" ".join(repr(float(v)) for v in spec.cup_xyz),
        rpy=" ".join(repr(float(v)) for v in spec.cup_rpy),
    )  # fmt: skip
    return ET.tostring(root, encoding="unicode")


def _mujoco_urdf_text(robot: str) -> str:
    """The URDF with the <mujoco> compiler element MuJoCo's importer needs."""
    spec = ROBOTS[robot]
    root = ET.fromstring(_urdf_text(robot))
    extension = ET.Element("mujoco")
    options = {"strippath": "true", "discardvisual": "true", "fusestatic": "false",
               "balanceinertia": "false", "angle": "radian"}  # fmt: skip
    if spec.mesh_dir is not None:
        options["meshdir"] = str(robots_dir() / spec.mesh_dir)
    ET.SubElement(extension, "compiler", **options)
    root.insert(0, extension)
    return ET.tostring(root, encoding="unicode")


def _mesh_files(robot: str) -> tuple[tuple[str, str], ...]:
    """The meshes the scene's URDF names, located in example-robot-data's folder."""
    prefix = "package://example-robot-data/robots/"
    names = {mesh.get("filename") for mesh in ET.fromstring(_urdf_text(robot)).iter("mesh")}
    return tuple((name, str(robots_dir() / name.removeprefix(prefix)))
                 for name in sorted(names) if name.startswith(prefix))


def _capsules(robot: str) -> dict[str, list[np.ndarray]]:
    """Per link, the segments (body origin -> each child joint origin) to cover by capsules."""
    root = ET.fromstring(_urdf_text(robot))
    segments: dict[str, list[np.ndarray]] = {}
    for joint in root.findall("joint"):
        parent = joint.find("parent").get("link")
        origin = joint.find("origin")
        xyz = np.array(origin.get("xyz", "0 0 0").split(), dtype=float)
        if np.linalg.norm(xyz) > 0.02 and joint.find("child").get("link") != "cup":
            segments.setdefault(parent, []).append(xyz)
    return segments


@functools.cache
def _add_lab(world: mujoco.MjsBody) -> None:
    """The lab around the robot: floor, table, the participant (a site and, for the eye, a
    body without contacts) and a light."""
    world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1],
        pos=[0, 0, TABLE_HEIGHT - 2 * TABLE_HALF_SIZE[2]], **_WORLD_GEOM,
    )  # fmt: skip
    world.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(TABLE_HALF_SIZE),
        pos=[*TABLE_CENTER_XY, TABLE_HEIGHT - TABLE_HALF_SIZE[2]],
        rgba=[0.6, 0.45, 0.3, 1], **_WORLD_GEOM,
    )  # fmt: skip
    world.add_site(name="person", pos=list(PERSON_POSITION), size=[0.03, 0, 0],
                   rgba=[0.2, 0.5, 0.9, 1])  # fmt: skip
    floor_z = TABLE_HEIGHT - 2 * TABLE_HALF_SIZE[2]
    world.add_geom(  # the participant's body, for the eye only (no contacts)
        name="person_body", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.18, 0, 0],
        fromto=[*PERSON_POSITION[:2], floor_z + 0.2, *PERSON_POSITION[:2], floor_z + 1.55],
        rgba=[0.2, 0.5, 0.9, 0.35], contype=0, conaffinity=0, group=1, mass=0,
    )  # fmt: skip
    world.add_light(name="top", pos=[0.3, 0, 2.5], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])


def _add_motors(mj_spec: mujoco.MjSpec, joint_names: tuple[str, ...],
                limits: np.ndarray) -> None:
    """One torque motor per joint, limited to the URDF's effort limit."""
    for name, limit in zip(joint_names, limits, strict=True):
        mj_spec.add_actuator(
            name=f"motor_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[1.0] + [0.0] * 9,
            biastype=mujoco.mjtBias.mjBIAS_NONE,
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE, ctrlrange=[-limit, limit],
        )  # fmt: skip


def _build(robot: str) -> Scene:
    spec = ROBOTS[robot]
    pin_model = pin.buildModelFromXML(_urdf_text(robot))
    joint_names = tuple(pin_model.names[1:])
    dof = int(pin_model.nv)
    continuous = np.array(
        [pin_model.joints[j].nq == 2 for j in range(1, pin_model.njoints)], dtype=bool
    )

    mj_spec = mujoco.MjSpec.from_string(_mujoco_urdf_text(robot))
    mj_spec.option.timestep = TIMESTEP
    # the URDF's visuals are already gone; keep the non-colliding geoms added below
    mj_spec.compiler.discardvisual = False
    mj_spec.modelname = f"phri_{robot}"
    for geom in mj_spec.geoms:
        geom.contype, geom.conaffinity = _ROBOT_GEOM["contype"], _ROBOT_GEOM["conaffinity"]
    if spec.mesh_dir is None:
        radii = dict(spec.capsule_radius)
        for link, segments in _capsules(robot).items():
            body = mj_spec.body(link)
            radius = radii.get(link, 0.01)  # the fingers are thin
            for end in segments:
                body.add_geom(
                    type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                    fromto=[0, 0, 0, *end],
                    size=[radius, 0, 0],
                    **_ROBOT_GEOM,
                )
    _add_lab(mj_spec.worldbody)
    cup_body = mj_spec.body("cup")
    for geom in cup_body.geoms:
        geom.rgba = [0.95, 0.95, 0.9, 1]
    cup_body.add_site(name="hand", size=[0.01, 0, 0])
    for joint_spec in mj_spec.joints:
        joint_spec.damping = [spec.damping, 0.0, 0.0]  # MuJoCo 4: polynomial damping
        joint_spec.armature = spec.armature
        joint_spec.frictionloss = 0.0
    limits = np.array([pin_model.effortLimit[i] for i in range(dof)])
    _add_motors(mj_spec, joint_names, limits)
    mj_model = mj_spec.compile()

    mj_joint_names = tuple(mj_model.joint(j).name for j in range(mj_model.njnt))
    if mj_joint_names != joint_names or mj_model.nv != dof or mj_model.nq != dof:
        raise RuntimeError(
            f"MuJoCo and Pinocchio disagree on the joints of {robot}: "
            f"{mj_joint_names} vs {joint_names}"
        )

    pin_model.armature[:] = spec.armature
    pin_model.damping[:] = spec.damping
    pin_model.friction[:] = 0.0

    q_lower = np.where(continuous, -2 * np.pi, mj_model.jnt_range[:, 0])
    q_upper = np.where(continuous, 2 * np.pi, mj_model.jnt_range[:, 1])
    home = np.array(spec.home, dtype=float)
    if home.shape != (dof,) or np.any(home < q_lower) or np.any(home > q_upper):
        raise RuntimeError(f"home configuration of {robot} is outside its joint limits")
    spheres = _table_spheres(spec, mj_model, pin_model, home, continuous)
    return Scene(
        robot_name=robot,
        dof=dof,
        joint_names=joint_names,
        mj_model=mj_model,
        pin_model=pin_model,
        hand_frame=int(pin_model.getFrameId("cup")),
        hand_body=int(mj_model.body("cup").id),
        hand_site=int(mj_model.site("hand").id),
        cup_axis=np.array([0.0, 0.0, 1.0]),
        table_height=TABLE_HEIGHT,
        person_position=np.array(PERSON_POSITION, dtype=float),
        person_site=int(mj_model.site("person").id),
        q_lower=q_lower,
        q_upper=q_upper,
        continuous=continuous,
        torque_limits=limits,
        velocity_limits=np.array([pin_model.velocityLimit[i] for i in range(dof)]),
        damping=np.full(dof, spec.damping),
        armature=np.full(dof, spec.armature),
        home=home,
        table_spheres=spheres,
        urdf=_urdf_text(robot),
        mesh_files=_mesh_files(robot),
        link_radii=spec.capsule_radius,
    )


def _geom_points(mj_model: mujoco.MjModel, mj_data: mujoco.MjData, geom: int) -> np.ndarray:
    """Points (M, 3) in the world whose convex hull is (about) the collision geom."""
    kind = mj_model.geom_type[geom]
    size = mj_model.geom_size[geom]
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = mj_model.geom_dataid[geom]
        start = mj_model.mesh_vertadr[mesh]
        local = mj_model.mesh_vert[start : start + mj_model.mesh_vertnum[mesh]].astype(float)
    else:
        angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])
        if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            local = np.concatenate([size[0] * ring + [0, 0, h] for h in (-size[1], size[1])])
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:  # rings along the axis and both caps
            heights = np.linspace(-size[1], size[1], 5)
            local = np.concatenate(
                [size[0] * ring + [0, 0, h] for h in heights]
                + [[[0, 0, size[1] + size[0]], [0, 0, -size[1] - size[0]]]]
            )
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            local = np.array(list(np.ndindex(2, 2, 2)), dtype=float) * 2 - 1
            local = local * size
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            local = size[0] * np.concatenate([np.eye(3), -np.eye(3)])
        else:
            raise RuntimeError(f"no collision points for MuJoCo geom type {kind}")
    rotation = mj_data.geom_xmat[geom].reshape(3, 3)
    return mj_data.geom_xpos[geom] + local @ rotation.T


def _table_spheres(spec, mj_model, pin_model, home, continuous) -> TableSpheres | None:
    """Cover each body from ``spec.table_bodies_from`` down the chain by spheres at most
    ``SPHERE_SPACING`` apart along its principal axis (every collision point lies in the
    sphere of its nearest centre), computed at ``home`` and expressed in the frame of the
    Pinocchio joint that moves the body."""
    if not spec.table_bodies_from:
        return None
    mj_data = mujoco.MjData(mj_model)
    mj_data.qpos[:] = home
    mujoco.mj_kinematics(mj_model, mj_data)
    pin_data = pin_model.createData()
    q_pin = []
    for j, value in enumerate(home):
        q_pin += [np.cos(value), np.sin(value)] if continuous[j] else [value]
    pin.forwardKinematics(pin_model, pin_data, np.array(q_pin))
    first = mj_model.body(spec.table_bodies_from).id
    joints, centers, radii, names = [], [], [], []
    for body in range(1, mj_model.nbody):
        ancestor = body
        while ancestor not in (0, first):
            ancestor = mj_model.body_parentid[ancestor]
        geoms = [g for g in range(mj_model.ngeom)
                 if mj_model.geom_bodyid[g] == body and mj_model.geom_contype[g]]  # fmt: skip
        if ancestor != first or not geoms:
            continue
        moving = body
        while mj_model.body_jntadr[moving] < 0:  # fixed bodies move with their parent
            moving = mj_model.body_parentid[moving]
        joint = pin_model.getJointId(mj_model.joint(mj_model.body_jntadr[moving]).name)
        points = np.concatenate([_geom_points(mj_model, mj_data, g) for g in geoms])
        mean = points.mean(axis=0)
        axis = np.linalg.svd(points - mean, full_matrices=False)[2][0]
        along = (points - mean) @ axis
        count = max(1, int(np.ceil((along.max() - along.min()) / SPHERE_SPACING)))
        spacing = (along.max() - along.min()) / count
        world = mean + np.outer(along.min() + spacing * (np.arange(count) + 0.5), axis)
        nearest = np.argmin(np.linalg.norm(points[:, None] - world[None], axis=2), axis=1)
        placement = pin_data.oMi[joint]
        for k in range(count):
            if not np.any(nearest == k):
                continue
            distance = np.linalg.norm(points[nearest == k] - world[k], axis=1).max()
            joints.append(joint)
            centers.append(placement.rotation.T @ (world[k] - placement.translation))
            radii.append(distance)
            names.append(mj_model.body(body).name)
    return TableSpheres(joint=np.array(joints, dtype=int), center=np.array(centers),
                        radius=np.array(radii), body=tuple(names))  # fmt: skip


def load_scene(robot: str = "panda") -> Scene:
    """The scene of ``robot`` ("panda" or "jaco") with private copies of both models.

    Parsing and compiling happen once per robot (cached); later calls copy the models.
    """
    if robot not in ROBOTS:
        raise ValueError(f"unknown robot {robot!r}; choose one of {sorted(ROBOTS)}")
    template = _build(robot)
    return _replace_models(
        template, copy.deepcopy(template.mj_model), pin.Model(template.pin_model)
    )


def _replace_models(scene: Scene, mj_model: mujoco.MjModel, pin_model: pin.Model) -> Scene:
    fields = {name: getattr(scene, name) for name in scene.__dataclass_fields__}
    fields.update(mj_model=mj_model, pin_model=pin_model)
    return Scene(**fields)
