"""The arm26 entity: MuJoCo's 2-link, 6-muscle planar arm, built in code.

Geometry follows MuJoCo's public ``arm26.xml`` (see BUILD_NOTES.md, "Geometry"), with the
paper's changes: the arm moves in a vertical (sagittal) plane under gravity, and the hand is the
tip of the forearm.

Model frame (metres): hinges rotate about +z; the arm lies in the x-y plane. Gravity points along
+x, so +x is *down* and +y is *forward*. At shoulder 0 rad the upper arm hangs straight down; at
elbow pi/2 the forearm points forward, putting the hand at (0.5, 0.5, 0).
"""

from dm_control import composer
from dm_control import mjcf
import numpy as np

MUSCLES = ("SF", "SE", "EF", "EE", "BF", "BE")
JOINTS = ("shoulder", "elbow")
UPPER_ARM_LENGTH = 0.5  # m
FOREARM_LENGTH = 0.5  # m
JOINT_RANGE_DEG = (0.0, 120.0)
GRAVITY = (9.81, 0.0, 0.0)  # m/s^2, along +x = down
PHYSICS_TIMESTEP = 0.002  # s

# Side sites 45 degrees below the arm. MuJoCo 4 picks the wrapping side differently from 3.x;
# with arm26's original x0 (0, -0.15, 0) / x1 (0.5, -0.15, 0) three tendon lengths jump by up to
# 0.56 m and the length-range computation fails. These positions reproduce MuJoCo 3.x lengths.
SIDE_SITE_X0 = (0.106, -0.106, 0.0)
SIDE_SITE_X1 = (0.606, -0.106, 0.0)

# Actuator length ranges (m) of the six muscle tendons, as MuJoCo computes them at compile time
# with the geometry above (`tests/test_arm.py` recomputes them and checks these values). Writing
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
    """Returns the arm's ``mjcf.RootElement``.

    Args:
      compute_length_ranges: if True, leave the muscle length ranges for MuJoCo to compute at
        compile time (used by the test that checks `MUSCLE_LENGTH_RANGES`).
    """
    root = mjcf.RootElement(model="arm26")
    root.compiler.angle = "degree"
    root.option.timestep = PHYSICS_TIMESTEP
    root.option.gravity = GRAVITY
    # The arm touches nothing; skipping collision detection makes stepping ~1.3x faster.
    root.option.flag.contact = "disable"
    root.visual.map.znear = 0.01
    root.visual.quality.shadowsize = 0

    root.default.joint.type = "hinge"
    root.default.joint.axis = (0, 0, 1)
    root.default.joint.limited = True
    root.default.joint.range = JOINT_RANGE_DEG
    root.default.joint.damping = 0.1
    # MuJoCo 4 muscles set no control range themselves: without it the action spec is +-1e10 and
    # negative commands silently do nothing.
    root.default.muscle.ctrllimited = True
    root.default.muscle.ctrlrange = (0, 1)

    wb = root.worldbody
    wb.add("light", pos=(0.3, 0.3, 3.0), dir=(0, 0, -1), directional=True)
    # Side view: image right = +y (forward), image up = -x (up).
    wb.add("camera", name="side", pos=(0.15, 0.35, 2.6), xyaxes=(0, 1, 0, -1, 0, 0), fovy=45)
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


class Arm(composer.Entity):
    """The arm26 musculoskeletal arm as a composer entity that owns its MJCF."""

    def _build(self, compute_length_ranges=False):
        self._mjcf_root = build_arm_mjcf(compute_length_ranges)
        self._hand = self._mjcf_root.find("site", "hand")
        self._joints = tuple(self._mjcf_root.find("joint", j) for j in JOINTS)
        self._actuators = tuple(self._mjcf_root.find("actuator", m) for m in MUSCLES)
        self._tendons = tuple(self._mjcf_root.find("tendon", m) for m in MUSCLES)

    @property
    def mjcf_model(self):
        return self._mjcf_root

    @property
    def hand(self):
        """The hand site at the forearm tip."""
        return self._hand

    @property
    def joints(self):
        return self._joints

    @property
    def actuators(self):
        return self._actuators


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


def within_joint_limits(shoulder, elbow):
    """True where both angles (rad) lie in the joint range."""
    lo, hi = np.deg2rad(JOINT_RANGE_DEG)
    s, e = np.asarray(shoulder), np.asarray(elbow)
    with np.errstate(invalid="ignore"):
        return (s >= lo) & (s <= hi) & (e >= lo) & (e <= hi)
