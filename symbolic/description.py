"""The robot description: a URDF parsed into constant data (Pinocchio-style "model").

A :class:`RobotDescription` holds what never changes during a run: the URDF text, Pinocchio's
numeric model (with the drive armature set), the end-effector frame, the joint limits and the
joint-side friction parameters of eq. (6). Workspaces and symbolic Functions live elsewhere.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Mapping

import numpy as np
import pinocchio as pin

from ospnn.core.config import FrictionConfig
from ospnn.core.errors import OspnnError
from ospnn.core.files import UnreadableInput, read_input
from ospnn.core.limits import MAX_NESTING

ROBOTS_DIR = Path(__file__).parent / "robots"
SHIPPED_ROBOTS = {
    "puma560": ROBOTS_DIR / "puma560.urdf",
    "ur5": ROBOTS_DIR / "ur5.urdf",  # example-robot-data 6.0.0, kinematics and inertia only
    "panda": ROBOTS_DIR / "panda.urdf",  # the same (SOURCES.md); 7 arm + 2 finger joints
}
TASK_DIMENSIONS = {"pose": 6, "position": 3}
"""Rows of the operational space per ``model.task``: the 6-D pose, or the 3-D frame position."""
_BASE_JOINT_TYPES = ("floating", "planar")
"""URDF joint types of a free-floating or mobile base: refused (fixed-base arms only)."""
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
"""The joint types of the URDF format."""
_RANGED_JOINT_TYPES = ("revolute", "prismatic")
"""Joint types whose ``<limit lower upper>`` ospnn needs: the joint's range (divergence check,
locked joints); urdfdom would take [0, 0] without them."""
OSPNN_NAMESPACE = "https://ospnn.invalid/urdf-extensions"
OSPNN_DRIVE_TAG = "ospnn:drive"  # <drive> in OSPNN_NAMESPACE, declared as xmlns:ospnn


class ModelError(OspnnError, ValueError):
    """The robot description (URDF file, frame name, drive data) is unusable."""


@dataclass(frozen=True)
class FrictionParameters:
    """Joint-side friction of eq. (6), per joint (arrays of shape (nv,), SI units).

    ``coulomb_pos`` applies for dq > 0 and ``coulomb_neg`` (a magnitude) for dq < 0, so the
    published asymmetric Tc+ / Tc- are used as measured: the motor turns at G dq, so for a
    negative gear ratio positive joint motion meets the motor's Tc- and vice versa.
    """

    viscous: np.ndarray
    """tau_vis = G^2 B (N m s/rad)."""
    coulomb_pos: np.ndarray
    """|G| Tc for positive joint velocity (N m)."""
    coulomb_neg: np.ndarray
    """|G| Tc for negative joint velocity, as a magnitude (N m)."""
    stiction_pos: np.ndarray
    """Extra breakaway torque at zero velocity for dq > 0 (N m)."""
    stiction_neg: np.ndarray
    """Extra breakaway torque at zero velocity for dq < 0, magnitude (N m)."""
    decay: float
    """tau_dec (s^2/rad^2): the Stribeck term decays as exp(-tau_dec dq^2)."""
    sign_smoothing_velocity: float
    """sgn(v) is tanh(v / this) (rad/s); 0 means the exact sign."""
    enabled: bool = True


@dataclass(frozen=True)
class RobotDescription:
    """Constant description of a fixed-base serial robot loaded from a URDF."""

    name: str
    urdf_path: Path
    urdf_text: str
    frame: str
    pin_model: pin.Model
    joint_names: tuple[str, ...]
    lower: np.ndarray
    """Joint position limits (rad), shape (nq,)."""
    upper: np.ndarray
    armature: np.ndarray
    """Drive armature G^2 Jm on M's diagonal (kg m^2), shape (nv,)."""
    gear_ratio: np.ndarray
    """Gear ratios G (motor turns per joint turn, signed); 1 where the URDF has no drive data."""
    friction: FrictionParameters
    locked_joints: tuple[tuple[str, float], ...] = ()
    """Joints of the URDF held fixed (name, position), sorted by name; the model has them removed
    (Pinocchio's reduced model), so ``joint_names``, nq and nv are those of the free joints."""
    task: str = "pose"
    """``pose`` (6-D) or ``position`` (3-D): see :attr:`task_dim`."""

    @property
    def task_dim(self) -> int:
        """Rows of the operational space: 6 for the pose task, 3 for the position task (the first
        three rows of J, the frame origin's linear velocity)."""
        return TASK_DIMENSIONS[self.task]

    @property
    def nq(self) -> int:
        """Size of the configuration vector q."""
        return self.pin_model.nq

    @property
    def nv(self) -> int:
        """Size of the velocity vector q̇ (the joints' count; nq = nv for the accepted robots)."""
        return self.pin_model.nv

    @property
    def frame_id(self) -> int:
        """Pinocchio's index of the end-effector frame."""
        return self.pin_model.getFrameId(self.frame)


EXAMPLE_ROBOT_DATA = "example-robot-data:"
"""``model.robot`` prefix of a URDF of the installed example-robot-data package (PyPI, optional)."""


def example_robot_data_path(relative: str) -> Path:
    """The file ``robots/<relative>`` of the installed example-robot-data package.

    Raises
    ------
    ModelError
        The package is not installed (``pip install 'ospnn[robots]'``) or has no such file.
    """
    import importlib.metadata

    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ModelError(f"model.robot = '{EXAMPLE_ROBOT_DATA}{relative}': the example-robot-data package is not "
                         "installed (pip install 'ospnn[robots]', about 400 MB of meshes)") from None
    robots = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    path = robots / relative
    if not path.is_file():
        raise ModelError(f"model.robot = '{EXAMPLE_ROBOT_DATA}{relative}': example-robot-data {dist.version} has no "
                         f"file {relative} below {robots}")
    return path


def resolve_urdf(robot: str | Path) -> Path:
    """Map a shipped robot name, ``example-robot-data:<path>`` or a path to an existing URDF file."""
    if isinstance(robot, str) and robot in SHIPPED_ROBOTS:
        return SHIPPED_ROBOTS[robot]
    if isinstance(robot, str) and robot.startswith(EXAMPLE_ROBOT_DATA):
        return example_robot_data_path(robot[len(EXAMPLE_ROBOT_DATA):])
    path = Path(robot)
    if not path.is_file():
        looks_like_name = isinstance(robot, str) and "/" not in robot and not robot.endswith(".urdf")
        what = "no shipped robot named" if looks_like_name else "no URDF file at"
        raise ModelError(
            f"model.robot: {what} '{robot}' (shipped robots: {', '.join(sorted(SHIPPED_ROBOTS))}; "
            "or give the path of a URDF file)"
        )
    return path


def load_description(
    robot: str | Path = "puma560",
    frame: str = "ee",
    friction: FrictionConfig | None = None,
    locked_joints: Mapping[str, float] | None = None,
    task: str = "pose",
    drives: Mapping[str, object] | None = None,
) -> RobotDescription:
    """Parse a URDF (shipped name or path) into a :class:`RobotDescription`.

    ``locked_joints`` (name -> position, rad or m) are removed with Pinocchio's
    ``buildReducedModel`` (the native component does the same); ``task`` is ``pose`` or
    ``position``; ``drives`` (joint name -> :class:`~ospnn.core.config.DriveConfig`, the
    configuration's ``[model.drives]``) give drive data with the meaning of ``<ospnn:drive>``,
    over the URDF's own for the joints they name.

    Raises :class:`ModelError` for a missing or malformed file, a model Pinocchio rejects, a
    free-floating or mobile base, continuous or other multi-coordinate joints (nq != nv), a
    frame that does not exist, an unknown locked joint or a locked value outside its limits, a
    task with more rows than the robot has free joints, or malformed drive data.
    """
    friction = friction or FrictionConfig()
    drives_config = drives
    locks = _locks(locked_joints)
    path = resolve_urdf(robot)
    try:
        text = read_input(path)
    except (OSError, UnicodeDecodeError, UnreadableInput) as exc:
        raise ModelError(f"{path}: cannot read the URDF file: {exc}") from None
    if "<!ENTITY" in text:  # a URDF needs none; one can expand to gigabytes ("billion laughs")
        raise ModelError(f"{path}: the URDF declares XML entities (<!ENTITY ...>); ospnn refuses them "
                         "(a URDF needs none, and urdfdom would not expand them as this check does)")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"{path}: malformed URDF XML: {exc}") from exc
    if root.tag != "robot":
        raise ModelError(f"{path}: the root element is <{root.tag}>, a URDF needs <robot>")
    if task not in TASK_DIMENSIONS:
        raise ModelError(f"model.task must be one of {', '.join(TASK_DIMENSIONS)}, got {task!r}")
    base = [(j.get("name"), j.get("type")) for j in root.iter("joint") if j.get("type") in _BASE_JOINT_TYPES]
    if base:
        raise ModelError(
            f"{path}: joint {base[0][0]!r} is of type {base[0][1]!r}, a free-floating or mobile base; "
            "ospnn controls fixed-base arms only"
        )
    check_link_tree(root, path)  # a URDF that is no tree can crash Pinocchio's parser
    failure = None
    with native_stderr() as urdfdom:  # the list is filled when the block ends
        try:
            model = pin.buildModelFromXML(text)
        except (RuntimeError, ValueError) as exc:
            failure = exc
    if failure is not None:
        said = f" (urdfdom: {'; '.join(urdfdom)})" if urdfdom else ""
        raise ModelError(f"{path}: Pinocchio cannot build a model: {failure}{said}") from failure
    if urdfdom:  # warnings of a model that loaded: shown, as urdfdom would have
        print("\n".join(f"urdfdom ({path.name}): {line}" for line in urdfdom), file=sys.stderr)
    if model.nq != model.nv or model.nv == 0:
        multi = [
            f"{model.names[j]} ({model.joints[j].shortname()}, nq = {model.nqs[j]}, nv = {model.nvs[j]})"
            for j in range(1, model.njoints) if model.nqs[j] != model.nvs[j]
        ]
        continuous = [j.get("name") for j in root.iter("joint") if j.get("type") == "continuous"]
        hint = (f"; continuous (unbounded revolute) joints {', '.join(continuous)} are stored as "
                "(cos, sin) by Pinocchio: give them <limit lower upper> and type 'revolute'"
                if continuous else "")
        raise ModelError(
            f"{path}: ospnn needs 1-DoF revolute/prismatic joints (nq == nv > 0); "
            f"this URDF gives nq = {model.nq}, nv = {model.nv}"
            + (f" (joints {', '.join(multi)})" if multi else "") + hint
        )
    all_joint_names = tuple(model.names[1:])
    if locks:
        model = _reduced_model(model, locks, path)
    if not model.existFrame(frame):
        names = sorted({f.name for f in model.frames})
        raise ModelError(f"{path}: no frame named {frame!r} (frames: {', '.join(names)})")
    same = [f for f in model.frames if f.name == frame]
    if len(same) > 1:  # a joint and a link of one name: which one is meant is not certain
        kinds = ", ".join(str(f.type).rsplit(".", 1)[-1].lower() for f in same)
        raise ModelError(f"{path}: model.frame = '{frame}' names {len(same)} frames ({kinds}); choose the frame of a "
                         f"link with a name of its own (the link after joint '{model.names[same[0].parentJoint]}')")
    joint_names = tuple(model.names[1:])
    if model.nv < TASK_DIMENSIONS[task]:
        raise ModelError(
            f"{path}: model.task = {task!r} has {TASK_DIMENSIONS[task]} rows, but the robot has only "
            f"{model.nv} free joints (nv = {model.nv}"
            + (f" after locking {len(locks)}" if locks else "") + ")"
            + ("; use model.task = 'position' (3 rows)" if task == "pose" and model.nv >= 3 else "")
        )
    drives = _read_drives(root, path, all_joint_names)
    for joint, drive in (drives_config or {}).items():
        if joint not in all_joint_names:
            raise ModelError(f"model.drives.{joint}: {path} has no joint named {joint!r} "
                             f"(joints: {', '.join(all_joint_names)})")
        drives[joint] = {name: getattr(drive, name) for name in _DRIVE_FIELDS}  # None: the URDF's friction
    drives = {j: d for j, d in drives.items() if j in joint_names}
    gear = np.array([drives[j]["gear_ratio"] if j in drives else 1.0 for j in joint_names])
    armature = np.array(
        [drives[j]["gear_ratio"] ** 2 * drives[j]["motor_inertia"] if j in drives else 0.0
         for j in joint_names]
    )
    model.armature[:] = armature
    friction_params = _friction_parameters(model, joint_names, drives, gear, friction)
    return RobotDescription(
        name=root.get("name", path.stem),
        urdf_path=path.resolve(),
        urdf_text=text,
        frame=frame,
        pin_model=model,
        joint_names=joint_names,
        lower=np.array(model.lowerPositionLimit),
        upper=np.array(model.upperPositionLimit),
        armature=armature,
        gear_ratio=gear,
        friction=friction_params,
        locked_joints=locks,
        task=task,
    )


@contextlib.contextmanager
def native_stderr() -> Iterator[list[str]]:
    """Collect what native code (urdfdom's console_bridge) writes on file descriptor 2 while the
    body runs; the yielded list is filled on exit with its message lines ("Error: ..." and the
    like, without the "at line N in <source>" lines).

    Captured into a temporary file (a pipe could fill and block the writer); when none can be
    made, nothing is captured and the list stays empty.
    """
    lines: list[str] = []
    try:
        sys.stderr.flush()
        sink = tempfile.TemporaryFile()
    except OSError:
        yield lines
        return
    with sink:
        saved = os.dup(2)
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            for line in sink.read(1 << 16).decode("utf-8", "replace").splitlines():
                line = " ".join(line.split())
                if line and not line.startswith("at line "):
                    lines.append(line)


def check_link_tree(root: ET.Element, path: Path) -> None:
    """Refuse a URDF whose links do not form a tree, or whose joints lack what their type needs.

    Checked on the parsed XML before Pinocchio (or the native tool) sees it: Pinocchio's parser
    can crash on a link graph with a loop, and it silently builds a wrong model from a link
    with two parent joints or a loop beside the tree. The checks: every link and joint named
    once; known joint types; every joint naming an existing parent and child link; one root
    link (no parent joint), every other link the child of exactly one joint and reached from
    the root; elements nested at most :data:`~ospnn.core.limits.MAX_NESTING` deep; and for
    revolute and prismatic joints a ``<limit>`` with finite ``lower <= upper``, ``effort`` and
    ``velocity`` (a ``<limit>`` of another joint needs finite numbers too).

    Raises
    ------
    ModelError
        Naming the link or the joint; graph problems read "Pinocchio cannot build a model: ...".
    """
    def refuse(problem: str):
        raise ModelError(f"{path}: Pinocchio cannot build a model: {problem}")

    if _element_depth(root) > MAX_NESTING:
        raise ModelError(f"{path}: XML elements nested more than {MAX_NESTING} deep, the limit "
                         "(ospnn.core.limits.MAX_NESTING; a URDF nests about five)")
    links: list[str] = []
    for element in root.findall("link"):
        name = element.get("name")
        if not name:
            refuse("a <link> has no name")
        if name in links:
            refuse(f"link {name!r} is defined twice")
        links.append(name)
    if not links:
        refuse("the URDF has no <link>")
    parent_of: dict[str, tuple[str, str]] = {}  # child link -> (joint, parent link)
    joints: list[str] = []
    for element in root.findall("joint"):
        name, kind = element.get("name"), element.get("type")
        if not name:
            refuse("a <joint> has no name")
        if name in joints:
            refuse(f"joint {name!r} is defined twice")
        joints.append(name)
        if kind not in JOINT_TYPES:
            refuse(f"joint {name!r} has the type {kind!r}, not one of {', '.join(JOINT_TYPES)}")
        ends = {}
        for end in ("parent", "child"):
            tag = element.find(end)
            link = tag.get("link") if tag is not None else None
            if not link:
                refuse(f"joint {name!r} has no <{end} link=\"...\"/>")
            if link not in links:
                refuse(f"joint {name!r} names the link {link!r} as its {end}, and the URDF has no such link")
            ends[end] = link
        if ends["parent"] == ends["child"]:
            refuse(f"joint {name!r} joins the link {ends['child']!r} to itself: the links do not form a tree")
        if ends["child"] in parent_of:
            other = parent_of[ends["child"]][0]
            refuse(f"link {ends['child']!r} is the child of two joints, {other!r} and {name!r}: "
                   "the links do not form a tree (a link has one parent joint)")
        parent_of[ends["child"]] = (name, ends["parent"])
        _check_limits(element, name, kind, path)
    roots = [link for link in links if link not in parent_of]
    if len(roots) > 1:
        shown = ", ".join(repr(r) for r in roots[:4]) + (", ..." if len(roots) > 4 else "")
        refuse(f"{len(roots)} links have no parent joint ({shown}): the links do not form one tree "
               "(a URDF has a single root link)")
    children: dict[str, list[str]] = {}
    for child, (_, parent) in parent_of.items():
        children.setdefault(parent, []).append(child)
    reached, stack = set(), list(roots)
    while stack:
        link = stack.pop()
        reached.add(link)
        stack.extend(children.get(link, ()))
    lost = [link for link in links if link not in reached]
    if lost:
        loop, link = [], lost[0]  # parents from an unreached link lead round a loop
        while parent_of[link][0] not in loop:
            loop.append(parent_of[link][0])
            link = parent_of[link][1]
        where = f"from the root link {roots[0]!r}" if roots else "from any root (every link has a parent joint)"
        loop.sort(key=joints.index)  # as the file lists them
        refuse(f"link {lost[0]!r} is not reached {where}: the joints {', '.join(repr(j) for j in loop)} "
               "close a loop, and the links do not form a tree")


def _element_depth(root: ET.Element) -> int:
    deepest, stack = 0, [(root, 1)]
    while stack:
        element, depth = stack.pop()
        deepest = max(deepest, depth)
        if deepest > MAX_NESTING:
            break
        stack.extend((child, depth + 1) for child in element)
    return deepest


def _check_limits(joint: ET.Element, name: str, kind: str, path: Path) -> None:
    limit = joint.find("limit")
    if limit is None:
        if kind in _RANGED_JOINT_TYPES:
            raise ModelError(f"{path}: joint {name!r} ({kind}) has no <limit lower upper effort velocity>: ospnn "
                             "needs its range, and urdfdom its effort and velocity limits")
        return
    values = {}
    for attribute in ("lower", "upper", "effort", "velocity"):
        raw = limit.get(attribute)
        if raw is None:
            continue
        try:
            values[attribute] = float(raw)
        except ValueError:
            raise ModelError(f"{path}: joint {name!r}: <limit {attribute}={raw!r}> is not a number") from None
        if not math.isfinite(values[attribute]):
            raise ModelError(f"{path}: joint {name!r}: <limit {attribute}={raw!r}> is not finite")
    missing = [a for a in ("effort", "velocity") if a not in values]
    if kind in _RANGED_JOINT_TYPES:
        missing = [a for a in ("lower", "upper") if a not in values] + missing
    if missing:
        raise ModelError(f"{path}: joint {name!r} ({kind}): <limit> needs {' and '.join(missing)}"
                         + (" (without lower and upper, urdfdom takes the range [0, 0])"
                            if "lower" in missing or "upper" in missing else " (urdfdom requires them)"))
    if "lower" in values and "upper" in values and values["lower"] > values["upper"]:
        raise ModelError(f"{path}: joint {name!r}: <limit lower={values['lower']:g} upper={values['upper']:g}> "
                         "has lower above upper")


def _locks(locked_joints: Mapping[str, float] | None) -> tuple[tuple[str, float], ...]:
    locks = []
    for name, value in sorted((locked_joints or {}).items()):
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ModelError(f"model.locked_joints.{name} must be a number, got {value!r}") from None
        if not math.isfinite(value):
            raise ModelError(f"model.locked_joints.{name} must be finite, got {value!r}")
        locks.append((str(name), value))
    return tuple(locks)


def _reduced_model(model: pin.Model, locks, path: Path) -> pin.Model:
    """Pinocchio's reduced model with the ``locks`` (checked: known 1-DoF joints, inside limits)."""
    reference = pin.neutral(model)
    ids = []
    for name, value in locks:
        if not model.existJointName(name):
            raise ModelError(
                f"model.locked_joints.{name}: {path} has no joint named {name!r} "
                f"(joints: {', '.join(model.names[1:])})"
            )
        j = model.getJointId(name)
        k = model.idx_qs[j]
        lo, hi = model.lowerPositionLimit[k], model.upperPositionLimit[k]
        if not lo <= value <= hi:
            raise ModelError(
                f"model.locked_joints.{name} = {value!r} is outside the joint's limits [{lo:g}, {hi:g}]"
            )
        reference[k] = value
        ids.append(j)
    if len(ids) == model.njoints - 1:
        raise ModelError(f"model.locked_joints locks every joint of {path}: nothing is left to control")
    return pin.buildReducedModel(model, ids, reference)


_DRIVE_FIELDS = (
    "gear_ratio",
    "motor_inertia",
    "motor_viscous",
    "motor_coulomb_pos",
    "motor_coulomb_neg",
)


def _read_drives(root: ET.Element, path: Path, joint_names) -> dict[str, dict[str, float]]:
    drives: dict[str, dict[str, float]] = {}
    for element in root.iter(f"{{{OSPNN_NAMESPACE}}}drive"):
        joint = element.get("joint")
        if joint not in joint_names:
            raise ModelError(f"{path}: <{OSPNN_DRIVE_TAG}> names unknown joint {joint!r}")
        values = {}
        for name in _DRIVE_FIELDS:
            raw = element.get(name)
            try:
                values[name] = float(raw)
            except (TypeError, ValueError):
                raise ModelError(
                    f"{path}: <{OSPNN_DRIVE_TAG} joint={joint!r}> attribute {name}={raw!r} "
                    "is missing or not a number"
                ) from None
            if not math.isfinite(values[name]):
                raise ModelError(f"{path}: {joint}.{name} = {raw!r} is not finite")
        if values["gear_ratio"] == 0 or values["motor_inertia"] < 0 or values["motor_viscous"] < 0:
            raise ModelError(f"{path}: {joint}: gear_ratio must be non-zero, inertia and viscous >= 0")
        drives[joint] = values
    return drives


def _friction_parameters(model, joint_names, drives, gear, cfg: FrictionConfig) -> FrictionParameters:
    viscous, c_pos, c_neg = [], [], []
    for k, joint in enumerate(joint_names):
        d = drives.get(joint, {})
        if d.get("motor_viscous") is not None:
            viscous.append(d["gear_ratio"] ** 2 * d["motor_viscous"])
        else:  # standard URDF <dynamics damping>
            viscous.append(float(model.damping[k]))
        if d.get("motor_coulomb_pos") is not None and d.get("motor_coulomb_neg") is not None:
            # the motor turns at G dq: for G < 0, positive joint motion is negative motor motion
            forward, backward = abs(d["motor_coulomb_pos"]), abs(d["motor_coulomb_neg"])
            if d["gear_ratio"] < 0:
                forward, backward = backward, forward
            c_pos.append(abs(d["gear_ratio"]) * forward)
            c_neg.append(abs(d["gear_ratio"]) * backward)
        else:  # standard URDF <dynamics friction>, symmetric
            c_pos.append(float(model.friction[k]))
            c_neg.append(float(model.friction[k]))
    c_pos, c_neg = np.array(c_pos), np.array(c_neg)
    return FrictionParameters(
        viscous=np.array(viscous),
        coulomb_pos=c_pos,
        coulomb_neg=c_neg,
        stiction_pos=cfg.stiction_ratio * c_pos,
        stiction_neg=cfg.stiction_ratio * c_neg,
        decay=1.0 / cfg.stribeck_velocity**2,
        sign_smoothing_velocity=cfg.sign_smoothing_velocity,
        enabled=cfg.enabled,
    )
