"""Forward kinematics of the IRB140 handle as a CasADi expression graph, for use inside CasADi NLPs.

The installed Pinocchio (pin 4.1.0) has no `pinocchio.casadi`, so this module builds the kinematic
chain itself, from the same MJCF the simulator loads (`controller.kinematics.MJCF_PATH`), read with
xml.etree: the bodies from <worldbody> down to the `handle` body, each body's `pos` and `quat`, each
hinge's `axis` and `pos`, and the sites `tool0`, `ft_sensor` and `grip`. The graph is built once in
`ca.SX`; everything is exposed as `ca.Function`s, which accept SX, MX or numbers (numpy in, `ca.DM` out).

Conventions (the same as `controller.kinematics.Kinematics`, which `tests/test_casadi_kinematics.py`
checks to 1e-12):
- q is the vector of hinge angles [rad] in chain order (j1..j6), the order of MuJoCo's qpos;
- positions are in the world frame [m]; R_world_X maps X-frame coordinates to world coordinates;
- the shoulder is the anchor of joint j2 (its body frame origin when the joint has no `pos`; Pinocchio's
  oMi of j2), a point on the J2 axis; the wrist is the anchor of j5 (where the J4, J5, J6 axes meet);
- J_grip (6, n) has rows [linear; angular] in world-aligned axes at the grip point (Pinocchio's
  LOCAL_WORLD_ALIGNED): linear = d p_world_grip / dq, column i of angular = world axis of hinge i.

Numeric use without allocation (the way `controller/axis_qp.py` calls its Functions):

    buf, run = kin.jacobian_grip.buffer()
    q, J_flat = np.zeros(6), np.zeros(36)
    J = J_flat.reshape(6, 6, order="F")  # a view: CasADi stores matrices column-major
    buf.set_arg(0, memoryview(q)); buf.set_res(0, memoryview(J_flat)); run()  # q[:] = ...; run() again

`set_res` takes only C-contiguous buffers; a C-ordered (6, 6) array passed directly receives J
transposed. All outputs are dense, so a buffer holds every entry (CasADi buffers hold the structural
nonzeros only, and ca.jacobian leaves some, e.g. dz/dq1).

Only what the model uses is supported; anything that would silently change the kinematics is refused
with a `CasadiKinematicsError`: orientations given other than by `quat` (euler, axisangle, xyaxes,
zaxis, site fromto), joints other than hinges, a nonzero joint `ref`, joint or site position/orientation
set through <default> classes (classes are not resolved here), <frame>/<include>/<replicate>/<attach>,
and joints outside the worldbody-to-handle chain (they would change the layout of q).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import casadi as ca
import numpy as np

from controller.kinematics import MJCF_PATH, SITES, KinematicsError, KinematicState

TIP_BODY = "handle"  # the chain ends at this body
SHOULDER_JOINT = "j2"
WRIST_JOINT = "j5"

_ORIENTATION_ATTRS = ("euler", "axisangle", "xyaxes", "zaxis")
_UNSUPPORTED_TAGS = ("frame", "include", "replicate", "attach")


class CasadiKinematicsError(KinematicsError):
    """The MJCF cannot be turned into a CasADi kinematic chain (unsupported or inconsistent content)."""


# --- MJCF parsing (plain numpy; no CasADi) --------------------------------------------------------


def _numbers(elem: ET.Element, attr: str, default: str, n: int) -> np.ndarray:
    text = elem.get(attr, default)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        values = np.zeros(0)
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise CasadiKinematicsError(
            f"<{elem.tag} name='{elem.get('name')}'>: {attr}='{text}' must be {n} finite numbers"
        )
    return values


def _rotation_from_quat(elem: ET.Element) -> np.ndarray:
    """R (3, 3) of a quaternion attribute (w x y z, normalised as MuJoCo does)."""
    quat = _numbers(elem, "quat", "1 0 0 0", 4)
    norm = float(np.linalg.norm(quat))
    if norm < 1e-12:
        raise CasadiKinematicsError(f"<{elem.tag} name='{elem.get('name')}'>: quat has zero norm")
    w, x, y, z = quat / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _placement(elem: ET.Element) -> tuple[np.ndarray, np.ndarray]:
    """(p, R) of a body or site relative to its parent body; only pos and quat are supported."""
    for attr in (*_ORIENTATION_ATTRS, "fromto"):
        if attr in elem.attrib:
            raise CasadiKinematicsError(
                f"<{elem.tag} name='{elem.get('name')}'>: attribute '{attr}' is not supported; "
                "give the orientation as quat (w x y z) and the position as pos"
            )
    return _numbers(elem, "pos", "0 0 0", 3), _rotation_from_quat(elem)


@dataclass(frozen=True)
class _Hinge:
    name: str
    axis: np.ndarray  # (3,) unit, in the body frame
    pos: np.ndarray  # (3,) anchor in the body frame


@dataclass(frozen=True)
class _Link:
    name: str
    p_parent_body: np.ndarray  # (3,)
    R_parent_body: np.ndarray  # (3, 3)
    hinges: tuple[_Hinge, ...]  # applied in document order, as MuJoCo does
    sites: dict[str, tuple[np.ndarray, np.ndarray]]  # name -> (p, R) in this body


def _hinge(joint: ET.Element) -> _Hinge:
    name = joint.get("name")
    if joint.tag == "freejoint" or joint.get("type", "hinge") != "hinge":
        kind = "free" if joint.tag == "freejoint" else joint.get("type")
        raise CasadiKinematicsError(f"joint '{name}': type '{kind}' is not supported; only hinge joints are")
    if not name:
        raise CasadiKinematicsError("every hinge on the chain needs a name")
    if _numbers(joint, "ref", "0", 1)[0] != 0.0:
        raise CasadiKinematicsError(f"joint '{name}': a nonzero ref is not supported")
    axis = _numbers(joint, "axis", "0 0 1", 3)
    norm = float(np.linalg.norm(axis))
    if norm < 1e-12:
        raise CasadiKinematicsError(f"joint '{name}': axis has zero length")
    return _Hinge(name, axis / norm, _numbers(joint, "pos", "0 0 0", 3))


def _check_supported(root: ET.Element) -> None:
    for tag in _UNSUPPORTED_TAGS:
        if root.find(f".//{tag}") is not None:
            raise CasadiKinematicsError(f"<{tag}> elements are not supported; use one flat MJCF file of bodies")
    for default in root.iter("default"):
        for joint in default.findall("joint"):
            bad = [a for a in ("pos", "axis", "ref") if a in joint.attrib]
            if joint.get("type", "hinge") != "hinge":
                bad.append("type")
            if bad:
                raise CasadiKinematicsError(
                    f"<default class='{default.get('class')}'> sets joint {', '.join(bad)}; "
                    "default classes are not resolved here, set these on the joint itself"
                )
        for site in default.findall("site"):
            bad = [a for a in ("pos", "quat", "fromto", *_ORIENTATION_ATTRS) if a in site.attrib]
            if bad:
                raise CasadiKinematicsError(
                    f"<default class='{default.get('class')}'> sets site {', '.join(bad)}; "
                    "default classes are not resolved here, set these on the site itself"
                )


def _parse_chain(mjcf_path: Path) -> tuple[_Link, ...]:
    """The bodies from worldbody down to TIP_BODY, root first."""
    if not mjcf_path.is_file():
        raise CasadiKinematicsError(f"robot model not found: {mjcf_path}")
    try:
        root = ET.parse(mjcf_path).getroot()
    except ET.ParseError as exc:
        raise CasadiKinematicsError(f"{mjcf_path}: not valid XML ({exc})") from exc
    _check_supported(root)
    worldbody = root.find("worldbody")
    if worldbody is None:
        raise CasadiKinematicsError(f"{mjcf_path} has no <worldbody>")

    parent = {child: elem for elem in worldbody.iter() for child in elem}
    tips = [b for b in worldbody.iter("body") if b.get("name") == TIP_BODY]
    if len(tips) != 1:
        raise CasadiKinematicsError(f"{mjcf_path}: expected one body named '{TIP_BODY}', found {len(tips)}")
    bodies = [tips[0]]
    while parent[bodies[-1]] is not worldbody:
        bodies.append(parent[bodies[-1]])
    bodies.reverse()

    on_chain = set(bodies)
    for body in worldbody.iter("body"):
        if body not in on_chain and (body.find("joint") is not None or body.find("freejoint") is not None):
            raise CasadiKinematicsError(
                f"body '{body.get('name')}' has a joint but is not on the chain to '{TIP_BODY}'; "
                "it would change the layout of q"
            )

    links = []
    for body in bodies:
        p, R = _placement(body)
        hinges = tuple(_hinge(j) for j in body if j.tag in ("joint", "freejoint"))
        sites = {s.get("name"): _placement(s) for s in body.findall("site") if s.get("name")}
        links.append(_Link(body.get("name"), p, R, hinges, sites))
    return tuple(links)


# --- the CasADi graph -----------------------------------------------------------------------------


def _axis_rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rodrigues' rotation about a constant unit axis; exact zeros of the axis stay structural zeros."""
    x, y, z = (float(v) for v in axis)
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s, c = ca.sin(angle), ca.cos(angle)
    return ca.DM(np.eye(3)) + s * ca.DM(K) + (1 - c) * ca.DM(K @ K)


@dataclass(frozen=True, eq=False)
class CasadiKinematics:
    """CasADi forward kinematics of the IRB140 handle, built once from the MJCF.

    Attributes (all `ca.Function`s take q (n,), n = number of hinges = 6 for the IRB140):
    - `fk_grip(q) -> (p_world_grip (3,), R_world_grip (3, 3))`
    - `points(q) -> (p_world_grip, p_world_shoulder, p_world_wrist)`, each (3,)
    - `jacobian_grip(q) -> J_grip (6, n)`, rows [linear; angular], world-aligned, at the grip point
    - `site_pose[name](q) -> (p_world_site, R_world_site)` for name in `SITES` (tool0, ft_sensor, grip)
    - `fk_all(q) -> (p_world_grip, R_world_grip, p_world_shoulder, p_world_wrist)`, what `fk` calls
    and `joint_names` (chain order = order of q). `fk(q)` works on SX/MX symbols (and on numbers).
    """

    mjcf_path: Path = MJCF_PATH
    joint_names: tuple[str, ...] = field(init=False)
    fk_grip: ca.Function = field(init=False, repr=False)
    points: ca.Function = field(init=False, repr=False)
    jacobian_grip: ca.Function = field(init=False, repr=False)
    fk_all: ca.Function = field(init=False, repr=False)
    site_pose: Mapping[str, ca.Function] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        path = Path(self.mjcf_path)
        object.__setattr__(self, "mjcf_path", path)
        links = _parse_chain(path)
        names = tuple(h.name for link in links for h in link.hinges)
        if len(set(names)) != len(names):
            raise CasadiKinematicsError(f"{path}: joint names on the chain are not unique: {names}")
        for needed in (SHOULDER_JOINT, WRIST_JOINT):
            if needed not in names:
                raise CasadiKinematicsError(f"{path}: joint '{needed}' is not on the chain to '{TIP_BODY}'")

        q = ca.SX.sym("q", len(names))
        p: ca.SX = ca.SX.zeros(3, 1)
        R: ca.SX = ca.SX.eye(3)
        anchors: dict[str, ca.SX] = {}
        axes: list[ca.SX] = []
        site_poses: dict[str, tuple[ca.SX, ca.SX]] = {}
        for link in links:
            p = p + ca.mtimes(R, ca.DM(link.p_parent_body))
            R = ca.mtimes(R, ca.DM(link.R_parent_body))
            for hinge in link.hinges:
                # MuJoCo: rotate the body about the axis through the anchor (p_body, R_body are
                # updated in place, so a later hinge on the same body sees the rotated frame).
                anchor = p + ca.mtimes(R, ca.DM(hinge.pos))
                anchors[hinge.name] = anchor
                axes.append(ca.mtimes(R, ca.DM(hinge.axis)))
                R = ca.mtimes(R, _axis_rotation(hinge.axis, q[len(axes) - 1]))
                p = anchor - ca.mtimes(R, ca.DM(hinge.pos))
            for site, (p_body_site, R_body_site) in link.sites.items():
                if site in site_poses:
                    raise CasadiKinematicsError(f"{path}: site '{site}' appears twice on the chain")
                site_poses[site] = (p + ca.mtimes(R, ca.DM(p_body_site)), ca.mtimes(R, ca.DM(R_body_site)))
        missing = [s for s in SITES if s not in site_poses]
        if missing:
            raise CasadiKinematicsError(f"{path}: site(s) {missing} are not on the chain to '{TIP_BODY}'")

        p_grip, R_grip = site_poses["grip"]
        p_sh, p_wr = anchors[SHOULDER_JOINT], anchors[WRIST_JOINT]
        J = ca.vertcat(ca.jacobian(p_grip, q), ca.horzcat(*axes))
        # Dense outputs: a ca.Function buffer writes only the structural nonzeros, and e.g. dz/dq1 of the
        # grip is a structural zero of ca.jacobian; a dense output keeps the buffer layout n x m.
        p_grip, R_grip, p_sh, p_wr, J = (ca.densify(e) for e in (p_grip, R_grip, p_sh, p_wr, J))
        site_poses = {s: (ca.densify(ps), ca.densify(Rs)) for s, (ps, Rs) in site_poses.items()}
        fn = ca.Function
        object.__setattr__(self, "joint_names", names)
        object.__setattr__(self, "fk_grip", fn("fk_grip", [q], [p_grip, R_grip], ["q"], ["p", "R"]))
        object.__setattr__(
            self, "points",
            fn("points", [q], [p_grip, p_sh, p_wr], ["q"], ["p_grip", "p_shoulder", "p_wrist"]),
        )
        object.__setattr__(self, "jacobian_grip", fn("jacobian_grip", [q], [J], ["q"], ["J"]))
        object.__setattr__(
            self, "fk_all",
            fn("fk_all", [q], [p_grip, R_grip, p_sh, p_wr], ["q"], ["p_grip", "R_grip", "p_shoulder", "p_wrist"]),
        )
        poses = {s: fn(f"pose_{s}", [q], list(site_poses[s]), ["q"], ["p", "R"]) for s in SITES}
        object.__setattr__(self, "site_pose", MappingProxyType(poses))

    @property
    def nq(self) -> int:
        """Number of hinges on the chain (the length of q)."""
        return len(self.joint_names)

    def fk(self, q):
        """(p_world_grip (3,), R_world_grip (3, 3), p_world_shoulder (3,), p_world_wrist (3,)) at q.

        q is a ca.SX or ca.MX column (n,) for symbolic use (SX expressions are inlined; MX gets a call
        node of the SX function), or numbers, which give ca.DM.
        """
        return tuple(self.fk_all(q))

    def functions(self) -> dict[str, ca.Function]:
        """The ready-made Functions by name: fk_grip, points, jacobian_grip, fk_all, pose_<site>."""
        out = {"fk_grip": self.fk_grip, "points": self.points, "jacobian_grip": self.jacobian_grip,
               "fk_all": self.fk_all}
        out.update({f"pose_{s}": f for s, f in self.site_pose.items()})
        return out


class KinematicStateFunction:
    """`Kinematics.compute` and `grip_position` evaluated through one CasADi Function each (the default engine of
    `controller.kinematics.Kinematics`; Pinocchio's is the reference, equal to ~1e-16).

    At six joints the cost of Pinocchio's per-period kinematics is its Python accessors (two frame placements,
    two joint placements, the Jacobian), not the arithmetic: one buffered call that writes every quantity into one
    flat array, copied once per call and cut into views, takes about half as long (timeit: 2.9 against 5.2 µs)."""

    def __init__(self, mjcf_path: Path = MJCF_PATH) -> None:
        ck = CasadiKinematics(mjcf_path)
        q = ca.SX.sym("q", ck.nq)
        p_grip, R_grip, p_shoulder, p_wrist = ck.fk_all(q)
        p_sensor, R_sensor = ck.site_pose["ft_sensor"](q)
        J = ck.jacobian_grip(q)
        # Row-major layout (numpy's): a matrix goes in transposed, as CasADi flattens column by column.
        flat = ca.vertcat(p_grip, ca.vec(R_grip.T), ca.vec(J.T), p_sensor, ca.vec(R_sensor.T), p_shoulder, p_wrist)
        self._q = np.zeros(ck.nq)
        self._state = np.zeros(flat.shape[0])
        self._grip = np.zeros(3)
        self._keep: list[object] = []  # the Functions and buffers the evaluations below run on
        self._run_state = self._buffered(ca.Function("kinematic_state", [q], [ca.densify(flat)]), self._state)
        self._run_grip = self._buffered(ca.Function("grip_position", [q], [ca.densify(p_grip)]), self._grip)

    def _buffered(self, function: ca.Function, out: np.ndarray) -> Callable[[], None]:
        """An evaluation of function(self._q) into `out`, without allocation."""
        buffer, run = function.buffer()
        buffer.set_arg(0, memoryview(self._q))
        buffer.set_res(0, memoryview(out))
        self._keep += [function, buffer]
        return run

    def state(self, q_rad: np.ndarray) -> KinematicState:
        self._q[:] = q_rad
        self._run_state()
        s = self._state.copy()  # the caller keeps the arrays: each call's are new
        return KinematicState(s[0:3], s[3:12].reshape(3, 3), s[12:48].reshape(6, 6), s[48:51],
                              s[51:60].reshape(3, 3), s[60:63], s[63:66])

    def grip_position(self, q_rad: np.ndarray) -> np.ndarray:
        self._q[:] = q_rad
        self._run_grip()
        return self._grip.copy()
