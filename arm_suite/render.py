"""Offscreen rendering of rollouts (no viewer).

`ensure_headless_gl()` picks an offscreen MuJoCo backend (EGL, else OSMesa) when the user chose
none and there is no display; it must run before dm_control is first imported, since
dm_control fixes its backend at import and, left to itself on a headless machine, tries GLFW
first and prints "GLFWError: (65550) ... DISPLAY environment variable is missing".
"""

import ctypes.util
import os

import numpy as np

DEFAULT_WIDTH = 480
DEFAULT_HEIGHT = 360
"""Video frame size, pixels (4:3, the smallest size at which the label stays legible)."""


def _library_exists(name):
    return ctypes.util.find_library(name) is not None


def ensure_headless_gl(environ=None, library_exists=_library_exists):
    """Sets MUJOCO_GL to an offscreen backend on a machine without a display.

    A MUJOCO_GL the user set always wins; with a display (DISPLAY or WAYLAND_DISPLAY set)
    nothing is chosen, so dm_control's default (GLFW, windowed) stays.  Otherwise 'egl' if
    libEGL is found, else 'osmesa' if libOSMesa is, else nothing (dm_control will say why).

    Args:
      environ: the environment mapping to read and update (default os.environ).
      library_exists: callable(name) -> bool (tests pass a fake).

    Returns:
      The MUJOCO_GL value now in effect ('' when none is set).
    """
    env = os.environ if environ is None else environ
    if env.get("MUJOCO_GL"):
        return env["MUJOCO_GL"]
    if env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"):
        return ""
    for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if library_exists(library):
            env["MUJOCO_GL"] = backend
            return backend
    return ""


def fast_render_settings(physics):
    """Turns off shadows, reflections and multisampling: ~10x faster software rendering."""
    physics.model.vis.quality.shadowsize = 0
    physics.model.vis.quality.offsamples = 0


def label_frame(frame, text):
    """Draws `text` (e.g. the cell and the time) in the top-left corner of an (H, W, 3) uint8
    frame, white on a dark box so it reads on any background; returns a new array."""
    from PIL import Image, ImageDraw, ImageFont  # deferred: only videos need Pillow

    image = Image.fromarray(np.asarray(frame, dtype=np.uint8))
    draw = ImageDraw.Draw(image)
    size = max(12, image.width // 32)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has one fixed-size default font
        font = ImageFont.load_default()
    box = draw.textbbox((6, 4), text, font=font)
    draw.rectangle((box[0] - 4, box[1] - 3, box[2] + 4, box[3] + 3), fill=(20, 20, 20))
    draw.text((6, 4), text, fill=(255, 255, 255), font=font)
    return np.asarray(image)


def render_frames(
    env,
    policy,
    num_steps=None,
    width=DEFAULT_WIDTH,
    height=DEFAULT_HEIGHT,
    camera_id="side",
    label=None,
    timestamp=True,
    every=1,
):
    """Runs one episode and returns frames (N, height, width, 3) uint8.

    Args:
      env: a composer.Environment from `arm_suite.load`.
      policy: callable(time_step) -> (6,) muscle commands in [0, 1].
      num_steps: stop early after this many control steps (None: until the episode ends).
      label: text drawn on every frame (e.g. the cell's name), before the time stamp.
      timestamp: draw the episode time 't = 0.12 s' (physics time, s) on every frame.
      every: render every `every`-th control step (and the last one): a 50 fps GIF keeps
        only every second frame of the 100 Hz control loop anyway.
    """
    fast_render_settings(env.physics)

    def frame():
        image = env.physics.render(height=height, width=width, camera_id=camera_id)
        parts = [label] if label else []
        if timestamp:
            parts.append(f"t = {env.physics.data.time:.2f} s")
        return label_frame(image, "   ".join(parts)) if parts else image

    time_step = env.reset()
    frames = [frame()]
    steps = 0
    while not time_step.last() and (num_steps is None or steps < num_steps):
        time_step = env.step(policy(time_step))
        steps += 1
        if steps % every == 0 or time_step.last():
            frames.append(frame())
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
