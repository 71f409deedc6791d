"""A second task on the same arm entity: hold a joint posture against gravity.

  python examples/hold_posture.py [--steps 200]

The whole task is the class below: the arm is mounted in a bare z-up composer arena (world
gravity, no arm_suite scene settings), its own observables (proprioception and hand kinematics)
are enabled, and the reward reads the joints through `physics.bind`. The script runs one episode
with a crude hand-written muscle controller and prints the mean reward.
"""

import argparse

from dm_control import composer
import numpy as np

from arm_suite.arm import JOINT_RANGE, Z_UP_MOUNT_QUAT, Arm


class HoldPosture(composer.Task):
    """Reward exp(-|q - posture|^2 / 0.1) for joint angles q (rad); 10 ms control, 2 ms physics."""

    def __init__(self, posture=(0.6, 1.2)):
        self._arena = composer.Arena()
        self.arm = Arm()
        self._arena.attach(self.arm).quat = Z_UP_MOUNT_QUAT  # gravity pulls along the arm's +x
        for obs in self.arm.observables.proprioception + self.arm.observables.kinematic_sensors:
            obs.enabled = True
        self.posture = np.asarray(posture, float)
        self.set_timesteps(control_timestep=0.01, physics_timestep=0.002)

    @property
    def root_entity(self):
        return self._arena

    def initialize_episode(self, physics, random_state):
        self.arm.set_joint_state(physics, random_state.uniform(*JOINT_RANGE, size=2))

    def get_reward(self, physics):
        error = physics.bind(self.arm.joints).qpos - self.posture
        return float(np.exp(-np.sum(error**2) / 0.1))


def flexor_controller(observation, posture):
    """Flexors (SF, EF, BF) on when a joint is below its target angle, extensors otherwise."""
    error = posture - observation["arm26/joint_positions"]
    shoulder, elbow = np.clip(5 * error, -1, 1)
    return np.clip([shoulder, -shoulder, elbow, -elbow, 0.5 * (shoulder + elbow), 0.0], 0, 1)


def main(steps=200, seed=0):
    """Runs one episode of `steps` control steps; returns the mean reward."""
    task = HoldPosture()
    env = composer.Environment(
        task, time_limit=steps * 0.01, random_state=seed, strip_singleton_obs_buffer_dim=True
    )
    time_step = env.reset()
    rewards = []
    while not time_step.last():
        time_step = env.step(flexor_controller(time_step.observation, task.posture))
        rewards.append(time_step.reward)
    return float(np.mean(rewards))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=200)
    args = parser.parse_args()
    print(f"mean reward over {args.steps} steps: {main(args.steps):.3f}")
