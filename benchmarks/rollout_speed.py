"""Speed of `analysis.rollouts.collect_rollouts`: 1000 evaluation rollouts of one agent.

  python benchmarks/rollout_speed.py [--rollouts 1000] [--compare 100] [--workdir DIR]

Trains a tiny-preset agent on hybrid_pos_vel_id3 in a temporary folder (a valid policy that
does not learn: it never reaches the target, so every rollout runs the full 3 s = 300 control
steps, the worst case), then times
  1. collect_rollouts(num_rollouts=1000, batch_size=50)       target: <= 60 s;
  2. batch_size=50 (and 10) against batch_size=1 on 100 rollouts (batched-vs-unbatched);
  3. a bare env.step loop over the same number of control steps (the floor set by arm_suite).
Wall and CPU seconds are both printed: on a shared machine the CPU time is the steadier one.
--workdir uses an existing trained workdir instead of training one.
"""

import argparse
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from analysis import rollouts as rollouts_lib  # noqa: E402
import arm_suite  # noqa: E402
import agents  # noqa: E402

TARGET_S = 60.0


def bare_step_rate(env_name, num_steps, seed=0):
    """Control steps/s of one flat evaluation environment driven by a fixed command."""
    env = arm_suite.load(env_name, seed=seed, evaluation=True, observation_mode="flat")
    command = np.full(6, 0.3)
    env.reset()
    start, cpu = time.perf_counter(), time.process_time()
    for _ in range(num_steps):
        if env.step(command).last():
            env.reset()
    return (num_steps / (time.perf_counter() - start), num_steps / (time.process_time() - cpu))


def timed_collect(env_name, policy, num_rollouts, batch_size):
    """(wall s, CPU s of this process, Rollouts).  On a shared machine the CPU time is the
    steadier figure: wall time also counts the time other processes held the cores."""
    start, cpu = time.perf_counter(), time.process_time()
    result = rollouts_lib.collect_rollouts(
        env_name, policy, num_rollouts=num_rollouts, batch_size=batch_size
    )
    return time.perf_counter() - start, time.process_time() - cpu, result


def main():
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--rollouts", type=int, default=1000)
    parser.add_argument(
        "--compare", type=int, default=100, help="rollouts for the batched-vs-unbatched comparison"
    )
    parser.add_argument("--env", default="hybrid_pos_vel_id3")
    parser.add_argument("--workdir", default=None, help="an existing trained workdir")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        workdir = args.workdir
        if workdir is None:
            from agents import training

            workdir = os.path.join(tmp, "tiny")
            start = time.perf_counter()
            training.train(workdir, env=args.env, preset="tiny", progress=False)
            print(f"trained a tiny-preset agent in {time.perf_counter() - start:.1f} s")
        policy = agents.load_policy(workdir)
        env_name = policy.env_name

        print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        seconds, cpu, result = timed_collect(env_name, policy, args.rollouts, batch_size=50)
        steps = int((result.lengths - 1).sum())
        print(
            f"collect_rollouts({env_name}, {args.rollouts} rollouts, batch_size=50): "
            f"{seconds:.1f} s wall ({cpu:.1f} s CPU), {args.rollouts / seconds:.1f} rollouts/s, "
            f"{steps / seconds:.0f} control steps/s ({steps / args.rollouts:.0f} steps a "
            f"rollout, success rate {result.success_rate:.2f})"
        )
        print(
            f"  wall time / {TARGET_S:.0f} s target = {seconds / TARGET_S:.2f}, CPU time / target "
            f"= {cpu / TARGET_S:.2f} ({'meets' if seconds <= TARGET_S else 'misses'} the target)"
        )

        bare, bare_cpu = bare_step_rate(env_name, min(steps, 20000))
        print(
            f"bare env.step loop: {bare:.0f} control steps/s wall ({bare_cpu:.0f} per CPU s) -> "
            f"the floor for {steps} steps is {steps / bare:.1f} s wall ({steps / bare_cpu:.1f} s "
            f"CPU); collect_rollouts runs at {steps / cpu / bare_cpu:.2f} of it (CPU)"
        )

        timings = {
            bs: timed_collect(env_name, policy, args.compare, batch_size=bs)[:2]
            for bs in (50, 10, 1)
        }
        print(
            f"{args.compare} rollouts (wall / CPU s): "
            + ", ".join(f"batch_size={bs} {w:.1f} / {c:.1f}" for bs, (w, c) in timings.items())
        )
        print(
            f"  batched (50) vs unbatched (1) speed ratio: wall "
            f"{timings[1][0] / timings[50][0]:.2f}x, CPU {timings[1][1] / timings[50][1]:.2f}x"
        )


if __name__ == "__main__":
    main()
