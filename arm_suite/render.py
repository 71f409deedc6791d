"""Offscreen rendering of rollouts (no viewer). Set MUJOCO_GL=egl before importing dm_control;
`ensure_headless_gl()` does that when nothing else chose a backend."""

import os

import numpy as np


def ensure_headless_gl():
    """Selects EGL for MuJoCo when no backend was set (call before dm_control is imported)."""
    os.environ.setdefault("MUJOCO_GL", "egl")


def fast_render_settings(physics):
    """Turns off shadows, reflections and multisampling: ~10x faster software rendering."""
    physics.model.vis.quality.shadowsize = 0
    physics.model.vis.quality.offsamples = 0


def render_frames(env, policy, num_steps=None, width=320, height=240, camera_id="side"):
    """Runs one episode and returns frames (T, height, width, 3) uint8.

    Args:
      env: a composer.Environment from `arm_suite.load`.
      policy: callable(time_step) -> (6,) muscle commands in [0, 1].
      num_steps: stop early after this many control steps (None: until the episode ends).
    """
    fast_render_settings(env.physics)
    time_step = env.reset()
    frames = [env.physics.render(height=height, width=width, camera_id=camera_id)]
    steps = 0
    while not time_step.last() and (num_steps is None or steps < num_steps):
        time_step = env.step(policy(time_step))
        frames.append(env.physics.render(height=height, width=width, camera_id=camera_id))
        steps += 1
    return np.stack(frames)


def write_video(frames, path, fps=100):
    """Writes frames (T, H, W, 3) uint8 to a GIF (or .mp4 if imageio-ffmpeg is present)."""
    import imageio.v2 as imageio  # deferred: only rendering needs it

    if not str(path).endswith(".gif"):
        raise ValueError(f"video path must end in .gif (got {path!r})")
    # GIF frame times are in centiseconds; 50 fps is the finest most viewers honour.
    step = max(1, int(round(fps / 50)))
    imageio.mimsave(path, list(frames[::step]), duration=1000 * step / fps, loop=0)
    return path
