"""The paper's reward terms as pure functions of physical quantities.

Symbols follow the paper (Methods, "Reward formulation"):
  r = c1 * r_sparse - c2 * r_optimal
  r_sparse = 0 if ||p_hand - p_goal|| <= p_tol and t_req holds, else -1
  r_optimal = (c3 * r_effort + c4 * r_jerk + c5 * r_work) / (c3 + c4 + c5)
"""

import math

import numpy as np

REQUIREMENTS = ("pos", "pos_vel", "pos_vel_acc")

C1, C2 = 0.2, 0.8  # weights of r_sparse and r_optimal
C3, C4, C5 = 1.0, 8.0, 1.0  # weights of effort, jerk and work inside r_optimal
JERK_NORMALISER = 1000.0  # m/s^3
WORK_NORMALISER = 100.0  # W


def _floats(vector):
    """A short vector as Python floats: on 2-6 element arrays, plain float arithmetic is several
    times faster than numpy's per-call overhead, and these run every control step."""
    return vector.tolist() if isinstance(vector, np.ndarray) else [float(v) for v in vector]


def _norm(vector):
    """Euclidean norm of a short vector."""
    return math.hypot(*_floats(vector))


def requirement_met(
    requirement, hand_velocity, hand_acceleration, velocity_tolerance, acceleration_tolerance
):
    """The paper's t_req: the extra condition of each task requirement.

    Args:
      requirement: 'pos' (none), 'pos_vel' (|v| <= v_tol) or 'pos_vel_acc' (also |a| <= a_tol).
      hand_velocity: (D,) m/s. hand_acceleration: (D,) m/s^2.
      velocity_tolerance: v_tol, m/s. acceleration_tolerance: a_tol, m/s^2.
    """
    if requirement == "pos":
        return True
    slow = _norm(hand_velocity) <= velocity_tolerance
    if requirement == "pos_vel":
        return bool(slow)
    if requirement == "pos_vel_acc":
        return bool(slow and _norm(hand_acceleration) <= acceleration_tolerance)
    raise ValueError(f"unknown requirement {requirement!r}; valid: {REQUIREMENTS}")


def is_success(
    hand_position,
    goal_position,
    position_tolerance,
    requirement,
    hand_velocity,
    hand_acceleration,
    velocity_tolerance,
    acceleration_tolerance,
):
    """True when the hand is within p_tol (m) of the goal and t_req holds."""
    close = math.dist(_floats(hand_position), _floats(goal_position)) <= position_tolerance
    return bool(close) and requirement_met(
        requirement, hand_velocity, hand_acceleration, velocity_tolerance, acceleration_tolerance
    )


def success_batch(
    hand_position,
    goal_position,
    position_tolerance,
    requirement,
    hand_velocity,
    hand_acceleration,
    velocity_tolerance,
    acceleration_tolerance,
):
    """`is_success` over a batch: positions, velocities, accelerations (N, D) in m, m/s, m/s^2;
    goal_position (N, D) or (D,) m. Returns (N,) bool. For replayed transitions (hindsight
    relabelling), where a Python loop per row would cost more than the learner."""
    if requirement not in REQUIREMENTS:
        raise ValueError(f"unknown requirement {requirement!r}; valid: {REQUIREMENTS}")
    hand_position = np.asarray(hand_position, np.float64)
    offset = hand_position - np.asarray(goal_position, np.float64)
    ok = np.einsum("nd,nd->n", offset, offset) <= position_tolerance**2
    if requirement != "pos":
        v = np.asarray(hand_velocity, np.float64)
        ok &= np.einsum("nd,nd->n", v, v) <= velocity_tolerance**2
    if requirement == "pos_vel_acc":
        a = np.asarray(hand_acceleration, np.float64)
        ok &= np.einsum("nd,nd->n", a, a) <= acceleration_tolerance**2
    return ok


def sparse_reward(success):
    """r_sparse: 0 on success, -1 otherwise (a cost on every step of movement time)."""
    return 0.0 if success else -1.0


def effort_cost(command):
    """r_effort: mean of the six muscle stimulation commands in [0, 1] (dimensionless)."""
    command = _floats(command)
    return sum(command) / len(command)


def jerk_cost(hand_acceleration, previous_hand_acceleration, control_timestep):
    """r_jerk: |a_t - a_{t-1}| / dt (m/s^3), divided by 1000 m/s^3."""
    change = math.dist(_floats(hand_acceleration), _floats(previous_hand_acceleration))
    return change / control_timestep / JERK_NORMALISER


def work_cost(joint_velocity, joint_torque):
    """r_work: |dphi1 * tau1| + |dphi2 * tau2| (W, rad/s times N m), divided by 100 W."""
    power = sum(abs(v * t) for v, t in zip(_floats(joint_velocity), _floats(joint_torque)))
    return power / WORK_NORMALISER


def optimal_cost(effort, jerk, work, c3=C3, c4=C4, c5=C5):
    """r_optimal: the weighted mean of the three normalised costs."""
    return (c3 * effort + c4 * jerk + c5 * work) / (c3 + c4 + c5)


def total_reward(r_sparse, r_optimal, use_optimality, c1=C1, c2=C2):
    """r = c1 r_sparse - c2 r_optimal; models without optimality principles drop the second term
    (and keep the c1 scale, so every model's time cost is the same per step)."""
    return c1 * r_sparse - (c2 * r_optimal if use_optimality else 0.0)
