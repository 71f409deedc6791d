"""Control steps/s of `arm_suite.load(...)` against a raw `mujoco.mj_step` loop on the same model.

  python benchmarks/env_speed.py [--steps 5000] [--env baseline_pos_id2]

Both loops apply a fresh random command every control step (5 physics steps of 2 ms). The raw
loop does nothing else; the composer loop also computes observations, reward and termination.
Target: composer >= 25 % of the raw rate.
"""

import argparse
import os
import sys
import time

import mujoco
import numpy as np

# Runnable from a checkout without installing it, like the other benchmarks.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import arm_suite  # noqa: E402


def composer_rate(env_name, steps, seed=0, observation_mode="flat"):
    env = arm_suite.load(env_name, seed=seed, observation_mode=observation_mode)
    rng = np.random.RandomState(seed)
    actions = rng.uniform(0, 1, (steps, 6))
    env.reset()
    start = time.perf_counter()
    for action in actions:
        if env.step(action).last():
            env.reset()
    return steps / (time.perf_counter() - start)


def raw_rate(env_name, steps, seed=0):
    env = arm_suite.load(env_name, seed=seed)
    model = env.physics.model.ptr
    data = mujoco.MjData(model)
    n_sub = int(round(env.control_timestep() / model.opt.timestep))
    rng = np.random.RandomState(seed)
    actions = rng.uniform(0, 1, (steps, 6))
    start = time.perf_counter()
    for i, action in enumerate(actions):
        data.ctrl[:] = action
        mujoco.mj_step(model, data, nstep=n_sub)
        if i % 300 == 299:
            mujoco.mj_resetData(model, data)
    return steps / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--env", default="baseline_pos_id2")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rates = {"raw": [], "flat": [], "dict": []}
    for _ in range(args.repeats):  # interleaved, so drifting machine load hits all three alike
        rates["raw"].append(raw_rate(args.env, args.steps))
        for mode in ("flat", "dict"):
            rates[mode].append(composer_rate(args.env, args.steps, observation_mode=mode))
    raw = max(rates["raw"])
    print(f"raw mujoco.mj_step loop:            {raw:8.0f} control steps/s (5 physics steps each)")
    for mode, label in (
        ("flat", "observation_mode='flat' (training)"),
        ("dict", "observation_mode='dict' (default)"),
    ):
        rate = max(rates[mode])
        print(
            f"composer, {label:33s} {rate:8.0f} control steps/s, ratio to raw {rate / raw:.3f}"
            "  (target >= 0.25)"
        )


if __name__ == "__main__":
    main()
