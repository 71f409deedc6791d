"""The arm26 entity: MuJoCo's 2-link, 6-muscle planar arm, built in code.

Geometry follows MuJoCo's public ``arm26.xml`` (see docs/design.md, "Geometry"), with the
paper's changes: the arm moves in a vertical (sagittal) plane under gravity, and the hand is the
tip of the forearm.

Base frame (metres), the frame of the arm's attachment point: hinges rotate about +z; the arm
lies in the x-y plane. The paper's task reads +x as *down* and +y as *forward*: gravity must
point along the base frame's +x (`GRAVITY`). At shoulder 0 rad the upper arm lies along +x
(hangs); at elbow pi/2 the forearm points along +y, putting the hand at (0.5, 0.5, 0).

Like dm_control's own entities the arm sets no global option (timestep, gravity, contacts): the
arena or task owns those. Its MJCF uses radians, so it attaches to any composer arena.
"""

from dm_control import composer
from dm_control import mjcf
from dm_control.composer.observation import observable
import mujoco
import numpy as np

MUSCLES = ("SF", "SE", "EF", "EE", "BF", "BE")
JOINTS = ("shoulder", "elbow")
UPPER_ARM_LENGTH = 0.5  # m
FOREARM_LENGTH = 0.5  # m
JOINT_RANGE_DEG = (0.0, 120.0)
JOINT_RANGE = tuple(float(a) for a in np.deg2rad(JOINT_RANGE_DEG))  # rad, as in the MJCF
# Gravity in the arm's base frame (m/s^2, along +x = down) that the reach task expects; the
# scene sets it (`reach.default_arena` does), never the entity.
GRAVITY = (9.81, 0.0, 0.0)
PHYSICS_TIMESTEP = 0.002  # s, the integration step the task sets
# Attachment-frame orientation (w, x, y, z) that mounts the arm in a z-up world such as a floor
# arena: base +x (down) along world -z, base +y (forward) along world +x, hinges along world -y.
Z_UP_MOUNT_QUAT = (0.5, 0.5, 0.5, -0.5)

# Side sites 45 degrees below the arm. MuJoCo 4 picks the wrapping side differently from 3.x;
# with arm26's original x0 (0, -0.15, 0) / x1 (0.5, -0.15, 0) three tendon lengths jump by up to
# 0.56 m and the length-range computation fails. These positions reproduce MuJoCo 3.x lengths.
SIDE_SITE_X0 = (0.106, -0.106, 0.0)
SIDE_SITE_X1 = (0.606, -0.106, 0.0)

# Actuator length ranges (m) of the six muscle tendons, as MuJoCo computes them at compile time
# with the geometry above (`tests/test_arm_suite.py` recomputes them and checks these values). Writing
# them into the MJCF skips a ~66 ms simulation-based computation on every compile.
MUSCLE_LENGTH_RANGES = {
    "SF": (0.10242545, 0.34038646),
    "SE": (0.34032594, 0.54986438),
    "EF": (0.01026212, 0.21645283),
    "EE": (0.21636362, 0.38406347),
    "BF": (0.33197492, 0.79995646),
    "BE": (0.79980284, 1.1770188),
}

_SITES_UPPER = {
    "s1": (0.15, 0.06, 0),
    "s2": (0.15, -0.06, 0),
    "s3": (0.4, 0.06, 0),
    "s4": (0.4, -0.06, 0),
    "s5": (0.25, 0.1, 0),
    "s6": (0.25, -0.1, 0),
}
_SITES_FOREARM = {"s7": (0.11, 0.05, 0), "s8": (0.11, -0.05, 0)}

# Each tendon path: sites by name, wraps as ('wrap', geom, sidesite-or-None).
_TENDON_PATHS = {
    "SF": ("s0", ("wrap", "shoulder", None), "s1"),
    "SE": ("s0", ("wrap", "shoulder", "x0"), "s2"),
    "EF": ("s3", ("wrap", "elbow", None), "s7"),
    "EE": ("s4", ("wrap", "elbow", "x1"), "s8"),
    "BF": ("s0", ("wrap", "shoulder", None), "s5", ("wrap", "elbow", None), "s7"),
    "BE": ("s0", ("wrap", "shoulder", "x0"), "s6", ("wrap", "elbow", "x1"), "s8"),
}


def build_arm_mjcf(compute_length_ranges=False):
    """Returns the arm's ``mjcf.RootElement`` (radians; no global options, lights or cameras).

    Args:
      compute_length_ranges: if True, leave the muscle length ranges for MuJoCo to compute at
        compile time (used by the test that checks `MUSCLE_LENGTH_RANGES`).
    """
    root = mjcf.RootElement(model="arm26")
    # Explicit, since MJCF's own default is degrees; composer arenas use radians too.
    root.compiler.angle = "radian"

    root.default.joint.type = "hinge"
    root.default.joint.axis = (0, 0, 1)
    root.default.joint.limited = True
    root.default.joint.range = JOINT_RANGE
    root.default.joint.damping = 0.1
    # The arm touches nothing, in any scene: its geoms are visual and wrapping surfaces only.
    root.default.geom.contype = 0
    root.default.geom.conaffinity = 0
    # MuJoCo 4 muscles set no control range themselves: without it the action spec is +-1e10 and
    # negative commands silently do nothing.
    root.default.muscle.ctrllimited = True
    root.default.muscle.ctrlrange = (0, 1)

    wb = root.worldbody
    # The base frame as a site: it survives the compiler fusing a static attachment frame into
    # the world, which an attachment frame body does not.
    wb.add("site", name="base", size=[0.005], group=composer.SENSOR_SITES_GROUP)
    sites = {"s0": wb.add("site", name="s0", pos=(-0.15, 0, 0), size=[0.02])}
    sites["x0"] = wb.add(
        "site", name="x0", pos=SIDE_SITE_X0, size=[0.02], rgba=(0, 0.7, 0, 1), group=1
    )

    upper = wb.add("body", name="upper_arm", pos=(0, 0, 0))
    upper.add(
        "geom",
        name="upper_arm",
        type="capsule",
        size=[0.045],
        fromto=(0, 0, 0, UPPER_ARM_LENGTH, 0, 0),
        rgba=(0.5, 0.1, 0.1, 1),
    )
    upper.add("joint", name="shoulder")
    geoms = {
        "shoulder": upper.add(
            "geom",
            name="shoulder",
            type="cylinder",
            pos=(0, 0, 0),
            size=(0.1, 0.05),
            rgba=(0.5, 0.1, 0.8, 0.5),
            mass=0,
            group=1,
        )
    }
    for name, pos in _SITES_UPPER.items():
        sites[name] = upper.add("site", name=name, pos=pos, size=[0.02])
    sites["x1"] = upper.add(
        "site", name="x1", pos=SIDE_SITE_X1, size=[0.02], rgba=(0, 0.7, 0, 1), group=1
    )

    fore = upper.add("body", name="forearm", pos=(UPPER_ARM_LENGTH, 0, 0))
    fore.add(
        "geom",
        name="forearm",
        type="capsule",
        size=[0.035],
        fromto=(0, 0, 0, FOREARM_LENGTH, 0, 0),
        rgba=(0.5, 0.1, 0.1, 1),
    )
    fore.add("joint", name="elbow")
    geoms["elbow"] = fore.add(
        "geom",
        name="elbow",
        type="cylinder",
        pos=(0, 0, 0),
        size=(0.08, 0.05),
        rgba=(0.5, 0.1, 0.8, 0.5),
        mass=0,
        group=1,
    )
    for name, pos in _SITES_FOREARM.items():
        sites[name] = fore.add("site", name=name, pos=pos, size=[0.02])
    fore.add("site", name="hand", pos=(FOREARM_LENGTH, 0, 0), size=[0.03], rgba=(0, 0, 1, 1))

    for muscle in MUSCLES:
        width = 0.009 if muscle.startswith("B") else 0.01
        tendon = root.tendon.add("spatial", name=muscle, width=width)
        for element in _TENDON_PATHS[muscle]:
            if isinstance(element, str):
                tendon.add("site", site=sites[element])
            else:
                _, geom, side = element
                if side is None:
                    tendon.add("geom", geom=geoms[geom])
                else:
                    tendon.add("geom", geom=geoms[geom], sidesite=sites[side])
        kwargs = {} if compute_length_ranges else {"lengthrange": MUSCLE_LENGTH_RANGES[muscle]}
        root.actuator.add("muscle", name=muscle, tendon=tendon, **kwargs)
    return root


class ArmObservables(composer.Observables):
    """The arm's own sensors (disabled until a task enables them, as composer entities do).

    Units: rad, rad/s; muscle activations in [0, 1]; muscle tension in N (positive when
    pulling); muscle-tendon lengths in m and their velocities in m/s; hand position (m) and
    velocity (m/s) in the arm's base frame.
    """

    @composer.observable
    def joint_positions(self):
        return observable.MJCFFeature("qpos", self._entity.joints)

    @composer.observable
    def joint_velocities(self):
        return observable.MJCFFeature("qvel", self._entity.joints)

    @composer.observable
    def muscle_activations(self):
        return observable.MJCFFeature("act", self._entity.actuators)

    @composer.observable
    def muscle_forces(self):
        # MuJoCo muscles report pulling as negative actuator force.
        actuators = self._entity.actuators
        return observable.Generic(lambda physics: -physics.bind(actuators).force)

    @composer.observable
    def muscle_lengths(self):
        return observable.MJCFFeature("length", self._entity.actuators)

    @composer.observable
    def muscle_velocities(self):
        return observable.MJCFFeature("velocity", self._entity.actuators)

    @composer.observable
    def hand_position(self):
        return observable.Generic(self._entity.hand_position)

    @composer.observable
    def hand_velocity(self):
        return observable.Generic(self._entity.hand_velocity)

    @property
    def proprioception(self):
        """Joint and muscle states."""
        return [
            self.joint_positions,
            self.joint_velocities,
            self.muscle_activations,
            self.muscle_forces,
            self.muscle_lengths,
            self.muscle_velocities,
        ]

    @property
    def kinematic_sensors(self):
        """Hand position and velocity in the base frame."""
        return [self.hand_position, self.hand_velocity]


class Arm(composer.Entity):
    """The arm26 musculoskeletal arm as a composer entity that owns its MJCF.

    Attach it to any arena (``arena.attach(Arm())``, optionally into a rotated frame so that
    gravity points along the base frame's +x); `reach.ReachTask` and
    `examples/hold_posture.py` are tasks built on it.
    """

    def _build(self, name="arm26", compute_length_ranges=False):
        self._mjcf_root = build_arm_mjcf(compute_length_ranges)
        if name:
            self._mjcf_root.model = name
        self._hand = self._mjcf_root.find("site", "hand")
        self._base = self._mjcf_root.find("site", "base")
        self._joints = tuple(self._mjcf_root.find("joint", j) for j in JOINTS)
        self._actuators = tuple(self._mjcf_root.find("actuator", m) for m in MUSCLES)
        self._tendons = tuple(self._mjcf_root.find("tendon", m) for m in MUSCLES)
        self._sites = tuple(self._mjcf_root.find_all("site"))
        self._bodies = tuple(self._mjcf_root.find_all("body"))

    def _build_observables(self):
        return ArmObservables(self)

    @property
    def mjcf_model(self):
        return self._mjcf_root

    @property
    def hand(self):
        """The hand site at the forearm tip."""
        return self._hand

    @property
    def base_site(self):
        """A site at the origin of the base frame (moves with whatever the arm is mounted on)."""
        return self._base

    @property
    def joints(self):
        """The hinges (shoulder, elbow), in `JOINTS` order."""
        return self._joints

    @property
    def actuators(self):
        """The six muscles, in `MUSCLES` order (controls in [0, 1])."""
        return self._actuators

    @property
    def tendons(self):
        """The six spatial tendons the muscles pull on, in `MUSCLES` order."""
        return self._tendons

    @property
    def sites(self):
        """Every site of the arm: base, tendon via points s0..s8, side sites x0, x1, hand."""
        return self._sites

    @property
    def bodies(self):
        """The upper arm and the forearm."""
        return self._bodies

    def base_pose(self, physics):
        """World position (3,) in m and rotation matrix (3, 3) of the arm's base frame."""
        base = physics.bind(self._base)
        return np.array(base.xpos), np.array(base.xmat).reshape(3, 3)

    def hand_position(self, physics):
        """Hand position (3,) in m in the base frame."""
        position, rotation = self.base_pose(physics)
        return (physics.bind(self._hand).xpos - position) @ rotation

    def hand_velocity(self, physics):
        """Hand linear velocity (3,) in m/s in the base frame (from the site Jacobian)."""
        jacp = np.zeros((3, physics.model.nv))
        mujoco.mj_jacSite(
            physics.model.ptr, physics.data.ptr, jacp, None, physics.bind(self._hand).element_id
        )
        _, rotation = self.base_pose(physics)
        return (jacp @ physics.data.qvel) @ rotation

    def set_joint_state(self, physics, positions, velocities=(0.0, 0.0)):
        """Sets the hinge angles (rad) and velocities (rad/s); zeroes muscle activations."""
        joints = physics.bind(self._joints)
        joints.qpos = positions
        joints.qvel = velocities
        physics.bind(self._actuators).act = 0.0


def hand_position_fk(shoulder, elbow):
    """Forward kinematics: joint angles (rad) -> hand (x, y) in m, model frame (+x down)."""
    a1 = np.asarray(shoulder)
    a12 = a1 + np.asarray(elbow)
    return np.stack(
        [
            UPPER_ARM_LENGTH * np.cos(a1) + FOREARM_LENGTH * np.cos(a12),
            UPPER_ARM_LENGTH * np.sin(a1) + FOREARM_LENGTH * np.sin(a12),
        ],
        axis=-1,
    )


def inverse_kinematics(x, y):
    """Joint angles (shoulder, elbow) in rad reaching (x, y), elbow in [0, pi]; NaN if unreachable.

    Only the elbow-positive branch exists within the joint range 0..120 degrees.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    l1, l2 = UPPER_ARM_LENGTH, FOREARM_LENGTH
    cos_elbow = (x**2 + y**2 - l1**2 - l2**2) / (2 * l1 * l2)
    with np.errstate(invalid="ignore"):
        elbow = np.arccos(np.where(np.abs(cos_elbow) <= 1, cos_elbow, np.nan))
    shoulder = np.arctan2(y, x) - np.arctan2(l2 * np.sin(elbow), l1 + l2 * np.cos(elbow))
    return shoulder, elbow


def within_joint_limits(shoulder, elbow, margin=0.0):
    """True where both angles (rad) lie in the joint range, at least `margin` (rad) inside
    both of its ends."""
    lo, hi = JOINT_RANGE[0] + margin, JOINT_RANGE[1] - margin
    s, e = np.asarray(shoulder), np.asarray(elbow)
    with np.errstate(invalid="ignore"):
        return (s >= lo) & (s <= hi) & (e >= lo) & (e <= hi)
