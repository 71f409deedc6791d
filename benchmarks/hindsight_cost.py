"""What hindsight relabelling costs per update round, next to the round itself.

Fills a replay with DEP-driven arm steps (the study preset's warm-up, shortened), then times,
in this one process: sampling a round's batches (`batch_iterations` x `batch_size`) without
and with relabelling (`mpo.hindsight_fraction`), and one jitted update round on them.

  python benchmarks/hindsight_cost.py [--env baseline_pos_vel_acc_id3] [--steps 100000]
      [--fractions 0.5,0.8]

Several fractions are timed on the same replay contents in the same process, so their costs
compare as ratios on a noisy machine.

Run it pinned and single-threaded for stable figures, e.g.
  XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" \\
    taskset -c 0 python benchmarks/hindsight_cost.py
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import numpy as np  # noqa: E402

from agents.config import apply_overrides  # noqa: E402
from agents.loop import Trainer  # noqa: E402
from agents.presets import get_preset  # noqa: E402
from agents.replay import Replay  # noqa: E402


def _time(fn, repeats):
    """Median seconds of `repeats` calls of fn()."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="baseline_pos_vel_acc_id3")
    parser.add_argument("--preset", default="study")
    parser.add_argument(
        "--fractions", default="0.5", help="comma-separated relabelled shares, each in (0, 1]"
    )
    parser.add_argument("--steps", type=int, default=100_000, help="DEP steps into the replay")
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    try:
        fractions = [float(f) for f in args.fractions.split(",")]
    except ValueError:
        parser.error(
            f"--fractions must be numbers in (0, 1] separated by commas, got {args.fractions!r}"
        )
    if not all(0 < f <= 1 for f in fractions):
        parser.error(f"--fractions must each be in (0, 1], got {args.fractions!r}")
    config = apply_overrides(
        get_preset(args.preset),
        [f"mpo.hindsight_fraction={fractions[0]}", f"mpo.steps_before_batches={10**9}"],
    )
    trainer = Trainer(args.env, 0, config)
    t0 = time.perf_counter()
    while trainer.steps < args.steps:
        trainer.collect()
    fill_s = time.perf_counter() - t0
    relabelling = trainer.replay
    plain = Replay(
        **{
            k: getattr(relabelling, k)
            for k in ("capacity", "n_step", "obs_dim", "act_dim", "num_envs")
        },
        discount=relabelling.gamma,
        seed=0,
    )
    plain.load_state_dict(relabelling.state_dict())
    share = (relabelling._data["lookahead"][: relabelling.total_rows] >= 2).mean()
    mpo = config.mpo
    rounds = {
        "plain": _time(
            lambda: plain.sample_many(mpo.batch_iterations, mpo.batch_size), args.repeats
        )
    }
    for fraction in fractions:
        # The share is read at each draw (Replay._relabel), so one replay serves every fraction.
        relabelling.hindsight_fraction = fraction
        rounds[fraction] = _time(
            lambda: relabelling.sample_many(mpo.batch_iterations, mpo.batch_size), args.repeats
        )
    batch = relabelling.sample_many(mpo.batch_iterations, mpo.batch_size)
    learner = trainer.learner
    trainer._round(learner, batch)  # compile
    update_s = _time(lambda: trainer._round(learner, batch)[0], args.repeats)
    print(
        f"{args.env}, preset {args.preset} ({mpo.batch_iterations} x {mpo.batch_size} per round, "
        f"n = {mpo.n_step}, horizon {relabelling.horizon} steps): {trainer.steps} DEP steps "
        f"in {fill_s:.0f} s, {100 * share:.1f} % of them relabelling candidates"
    )
    print(f"sample a round, plain:                      {1e3 * rounds['plain']:7.2f} ms")
    print(f"update round (jitted):                      {1e3 * update_s:7.2f} ms")
    for fraction in fractions:
        extra = rounds[fraction] - rounds["plain"]
        print(
            f"sample a round, relabelling {fraction:.2f} of it:     {1e3 * rounds[fraction]:7.2f} ms"
            f"  (+{1e3 * extra:.2f} ms: +{100 * extra / (rounds['plain'] + update_s):.1f} % on "
            "sample + update)"
        )
    print("(a round every steps_between_batches env steps; acting and physics come on top)")


if __name__ == "__main__":
    main()
