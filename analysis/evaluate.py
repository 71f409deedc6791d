r"""Evaluate one trained agent the paper's way and write its metrics, figures and video.

  python -m analysis.evaluate --workdir runs/h3 [--rollouts 1000] [--sample] [--seed 0] \
      [--novideo] [--greedy_action mean|executed_mean]
  arm-evaluate --workdir runs/h3

Pipeline of `evaluate_workdir` (choices, see docs/design.md, "Analysis"):
  1. `analysis.rollouts.collect_rollouts`: N rollouts (default 1000) of the workdir's policy in
     its own environment (`policy.env_name`) with the paper's fixed evaluation target and the
     default 3 s time limit; the run's deterministic action by default (`deterministic`: its
     `greedy_action`, the policy mean or the mean of the executed clipped action; on a
     noise-free model the rollouts are then all identical).
  2. The `analysis.preprocessing` pipeline (`mean_normalised_rollouts`, step by step): every
     rollout (successful or not) is time-normalised over its whole length (reset to
     termination) onto `num_points` points; rollouts whose speed integral (path length, m)
     lies outside Tukey's fences (`outlier_factor` IQRs, default 1.5) are dropped; the kept
     ones are averaged.  Position, speed (|v| per rollout, then averaged), activations and
     commands share one keep mask.  Identical rollouts (a deterministic policy on a noise-free
     model) skip the filter: their speed integrals differ by float rounding only.
  3. Metrics of the mean rollout: p_line = `straight_line_r2` (arc-length reading) of the mean
     hand path (x, y) against the straight movement from `arm_suite.START_HAND` to the cell's
     tolerance disc around `arm_suite.EVALUATION_TARGET`; v_bell = `bell_shape_r2` of the mean
     speed on normalised time (dt = 1 / (num_points - 1)), with its validity margin
     (v_bell_margin, m/s: the smaller distance of the deepest dip on either side of the peak
     under 10 % of the peak; < 0 = invalid); u_triphasic = `triphasic_score` of the burst
     reading of `pair_patterns` of the mean activations, with u_triphasic_pairs = the number
     of triphasic pairs (the table's asterisk when >= 2) and u_triphasic_sequence = each
     pair's phase sequence ('F-E-F', 'oscillating (9)', 'none').
  4. Movement time: mean and std (ddof=0) of the success times of all successful rollouts
     (not only the kept ones); NaN with a warning and a note when none succeeded.  Beside it,
     reach_time (mean and std, s, over the same rollouts): when the hand last enters the
     cell's tolerance disc (`metrics.reach_time`), so that movement_time - reach_time is the
     time spent stopping inside it (the velocity and acceleration requirements).
Outputs, in `<workdir>/evaluation/`: metrics.json (NaN written as null: read it back with
`load_metrics`, which restores NaN), rollouts.npz, hand_paths.png, velocity_profiles.png,
muscle_patterns.png, table.md and table.csv (this cell in the paper's layout), rollout.gif
(480 x 360, labelled with the cell and the time).
"""

import json
import math
import os
import warnings
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np  # noqa: E402

import arm_suite  # noqa: E402
from agents.files import to_json_types, write_json_atomic, write_npz_atomic  # noqa: E402
from agents.mpo.acting import GREEDY_ACTIONS  # noqa: E402
from analysis import figures, metrics, preprocessing, table  # noqa: E402
from analysis import rollouts as rollouts_lib  # noqa: E402

__all__ = [
    "EvaluationWarning",
    "evaluate_workdir",
    "evaluate_rollouts",
    "evaluation_dir",
    "load_profiles",
    "write_profiles",
    "PROFILES_FILE",
    "load_metrics",
    "main",
    "EVALUATION_DIR",
    "NUMERIC_KEYS",
]

EVALUATION_DIR = "evaluation"
NUMERIC_KEYS = (
    "p_line",
    "v_bell",
    "v_bell_margin",
    "u_triphasic",
    "u_triphasic_pairs",
    "u_triphasic_slopes",
    "u_triphasic_rollout_fraction",
    "v_bell_misfit_left",
    "v_bell_misfit_right",
    "v_skewness",
    "hand_speed_peak_mean",
    "hand_speed_peak_max",
    "hand_acceleration_peak_mean",
    "hand_acceleration_peak_max",
    "movement_time",
    "movement_time_std",
    "reach_time",
    "reach_time_std",
    "success_rate",
)
"""Top-level metrics.json keys that are numbers; `load_metrics` turns their nulls into NaN."""


PROFILES_FILE = "profiles.npz"
"""The evaluation's mean rollout in normalised time and its movement times (~10 KB): what the
study's composite figures draw, small enough to ship with a results folder (rollouts.npz is
not)."""


def write_profiles(path, arrays, rollouts):
    """profiles.npz: mean_hand_position (P, 3) m, mean_speed (P,) m/s, mean_activation (P, 6)
    in arm_suite.MUSCLES order, over the kept rollouts; movement_time (K,) s of each successful
    rollout."""
    success = np.asarray(rollouts.success, bool)
    data = dict(
        mean_hand_position=np.asarray(arrays["mean_hand_position"], np.float32),
        mean_speed=np.asarray(arrays["mean_speed"], np.float32),
        mean_activation=np.asarray(arrays["mean_activation"], np.float32),
        movement_time=np.asarray(rollouts.movement_time, np.float32)[success],
    )
    write_npz_atomic(path, data, compressed=True)


def load_profiles(workdir_or_dir) -> Optional[Dict[str, np.ndarray]]:
    """A run's evaluation/profiles.npz (or that file in the folder given) as arrays; None when
    absent or unreadable."""
    path = os.path.join(workdir_or_dir, PROFILES_FILE)
    if not os.path.exists(path):
        path = os.path.join(workdir_or_dir, EVALUATION_DIR, PROFILES_FILE)
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError):
        return None


def evaluation_dir(policy_step=None):
    """The folder (relative to a run's workdir) an evaluation writes by default: `evaluation`
    for the latest policy, `evaluation_policy_<step>` for a snapshot."""
    return EVALUATION_DIR if policy_step is None else f"{EVALUATION_DIR}_policy_{int(policy_step)}"


def _strict_json(value):
    # metrics.json and the CLI's line stay strict JSON: an invalid metric (NaN) is null.
    return to_json_types(value, nonfinite_as_none=True)


class EvaluationWarning(UserWarning):
    """Warned for degenerate evaluations (no success, identical rollouts, a single rollout)."""


def load_metrics(path) -> Dict:
    """Reads a metrics.json (or `<workdir>/evaluation/metrics.json` given a workdir) and turns
    the nulls of `NUMERIC_KEYS` back into NaN, so that `analysis.table` shows an invalid value
    as '-' (None would mean 'not run', a blank cell)."""
    path = os.fspath(path)
    if os.path.isdir(path):
        candidate = os.path.join(path, EVALUATION_DIR, "metrics.json")
        path = candidate if os.path.exists(candidate) else os.path.join(path, "metrics.json")
    with open(path) as f:
        data = json.load(f)
    for key in NUMERIC_KEYS:
        if key in data and data[key] is None:
            data[key] = float("nan")
    return data


IDENTICAL_ATOL = 1e-6
"""m: rollouts whose hand paths agree this closely count as identical (a batched float32 policy
gives noise-free rollouts that differ by ~1e-8 m of rounding, see analysis.rollouts)."""


def _identical(signals: Sequence[np.ndarray]) -> bool:
    first = signals[0]
    return all(
        s.shape == first.shape and np.allclose(s, first, rtol=0.0, atol=IDENTICAL_ATOL)
        for s in signals[1:]
    )


def _profile_shape(mean_speed, fit, num_points) -> Dict:
    """The mean speed profile's shape beyond v_bell: RMS misfit (m/s) of the fitted Gaussian
    before and after its peak inside the fitted window (NaN when the fit is invalid), and the
    skewness of the profile read as a distribution over normalised time (> 0: the peak comes
    early and the tail is long)."""
    left = right = float("nan")
    if fit.valid:
        t = fit.window_time
        residual = mean_speed[fit.onset : fit.offset + 1] - fit.evaluate(t)
        before, after = residual[t < fit.mu], residual[t >= fit.mu]
        if before.size:
            left = float(np.sqrt(np.mean(before**2)))
        if after.size:
            right = float(np.sqrt(np.mean(after**2)))
    t = np.linspace(0.0, 1.0, num_points)
    weight = np.clip(np.asarray(mean_speed, float), 0.0, None)
    skew = float("nan")
    if np.all(np.isfinite(weight)) and weight.sum() > 0:
        centre = np.sum(t * weight) / weight.sum()
        var = np.sum((t - centre) ** 2 * weight) / weight.sum()
        if var > 0:
            skew = float(np.sum((t - centre) ** 3 * weight) / weight.sum() / var**1.5)
    return dict(v_bell_misfit_left=left, v_bell_misfit_right=right, v_skewness=skew)


def _third_phase(pattern, num_points) -> float:
    """Duration of a triphasic pair's third phase as a fraction of the movement (normalised
    time): from its take-over to the next change, or to the movement's end."""
    changes = pattern.change_indices
    end = changes[2] if len(changes) > 2 else num_points - 1
    return float((end - changes[1]) / (num_points - 1))


def _peaks(rollouts, keep) -> Dict:
    """The hand's peak speed (m/s) and acceleration (m/s^2, 10 ms finite differences of the
    velocity, as the task's requirements read it) of each kept rollout: mean and maximum."""
    speeds, accels = [], []
    for i in np.flatnonzero(keep):
        speeds.append(float(np.max(rollouts.speed[i])))
        v = np.asarray(rollouts.hand_velocity[i], float)
        if len(v) > 1:
            accels.append(float(np.max(np.linalg.norm(np.diff(v, axis=0), axis=1)) / rollouts.dt))
    out = {}
    for name, values in (("hand_speed_peak", speeds), ("hand_acceleration_peak", accels)):
        out[f"{name}_mean"] = float(np.mean(values)) if values else float("nan")
        out[f"{name}_max"] = float(np.max(values)) if values else float("nan")
    return out


def _triphasic_per_rollout(activations) -> Dict:
    """The burst reading of u_triphasic on each rollout's own (time-normalised) activations
    (N, P, 6): the fraction of rollouts scoring 1 ('score') and, per pair, the fraction in
    which that pair is triphasic ('pairs').  Identical rollouts are read once."""
    distinct = activations[:1] if _identical(list(activations)) else activations
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a flat rollout's degenerate pair reads as not triphasic
        readings = [metrics.triphasic_pairs(a, arm_suite.MUSCLES) for a in distinct]
    return dict(
        score=float(np.mean([metrics.triphasic_score(r) for r in readings])),
        pairs={k: float(np.mean([r[k] for r in readings])) for k in readings[0]},
    )


def evaluate_rollouts(
    rollouts: rollouts_lib.Rollouts,
    outlier_factor: float = 1.5,
    num_points: int = 100,
    target_radius: float = 0.0,
) -> Tuple[Dict, Dict]:
    """Preprocessing and metrics of collected rollouts (no files; warnings are emitted).

    target_radius: the cell's position tolerance (m); p_line's straight movement ends where the
    mean path enters (or comes nearest to) that disc (`metrics.straight_line_r2`); reach_time
    is when each successful rollout last enters it (NaN when 0).

    Returns:
      (results, arrays): results is the metrics dict (NaN for undefined values, see the module
      docstring); arrays holds the mean rollout ('mean_hand_position' (P, 3), 'mean_speed' (P,),
      'mean_activation' (P, 6), 'mean_command' (P, 6)), the 'normalised_speed' (N, P) of every
      rollout, the 'keep' mask (N,) and the v_bell 'fit' (`metrics.GaussianFit`).
    """
    n = rollouts.num_rollouts
    notes: List[str] = []
    if n == 0:
        raise ValueError("no rollouts to evaluate")
    identical = False
    if n == 1:
        warnings.warn(
            "a single rollout: the outlier filter keeps it and the mean is that rollout",
            EvaluationWarning,
            stacklevel=2,
        )
        notes.append("single rollout: no averaging")
    elif _identical(rollouts.hand_position):
        identical = True
        warnings.warn(
            f"all {n} rollouts are identical (a deterministic policy on a noise-free "
            "model): the mean is that one rollout",
            EvaluationWarning,
            stacklevel=2,
        )
        notes.append(
            f"all {n} rollouts identical (deterministic policy, noise-free model): "
            "outlier filter skipped"
        )

    # One stacked signal per rollout so that every channel is normalised, filtered and averaged
    # with the same keep mask: hand position (3), speed (1), activation (6), command (6).  This
    # is `preprocessing.mean_normalised_rollouts` step by step, except that identical rollouts
    # skip the filter: their speed integrals differ only by float rounding (~1e-10 m), and
    # Tukey's fences around an IQR of rounding noise would drop some of them at random.
    stacked = [
        np.concatenate([p, v[:, None], a, c], axis=1)
        for p, v, a, c in zip(
            rollouts.hand_position,
            rollouts.speed,
            rollouts.muscle_activation,
            rollouts.muscle_command,
        )
    ]
    normalised = preprocessing.normalise_rollouts(stacked, num_points)
    integrals = preprocessing.speed_integrals(rollouts.speed, rollouts.dt)
    if identical:
        keep = np.isfinite(integrals)
    else:
        keep = preprocessing.remove_outliers(integrals, method="tukey", factor=outlier_factor)
    mean = preprocessing.mean_of_kept(normalised, keep)
    kept = int(keep.sum())
    if kept == 0:
        notes.append("no rollout kept by the outlier filter: metrics undefined")
    mean_path, mean_speed = mean[:, 0:3], mean[:, 3]
    mean_act, mean_cmd = mean[:, 4:10], mean[:, 10:16]
    normalised_speed = normalised[:, :, 3]

    start = np.asarray(arm_suite.START_HAND, float)[:2]
    target = np.asarray(arm_suite.EVALUATION_TARGET, float)[:2]
    p_line = metrics.straight_line_r2(
        mean_path[:, :2], start, target, target_radius=float(target_radius or 0.0)
    )
    fit = metrics.fit_gaussian_profile(mean_speed, dt=1.0 / (num_points - 1))
    patterns = metrics.pair_patterns(mean_act, arm_suite.MUSCLES)
    pairs = {k: p.triphasic for k, p in patterns.items()}
    phases = {k: p.n_phases for k, p in patterns.items()}
    labels = {k: p.label for k, p in patterns.items()}
    if kept == 0:
        u_triphasic, n_pairs = float("nan"), float("nan")
    else:
        u_triphasic, n_pairs = metrics.triphasic_score(pairs), int(sum(pairs.values()))
    # Two other readings of the same activations, for the protocol's checks: the paper's
    # literal slope reading on the mean, and the burst reading on each kept rollout (a mean
    # over rollouts that vary in timing can blur a third burst that every rollout has).
    slopes = metrics.pair_patterns(mean_act, arm_suite.MUSCLES, method="slopes")
    slope_pairs = {k: bool(p.triphasic) for k, p in slopes.items()}
    per_rollout = _triphasic_per_rollout(normalised[keep][:, :, 4:10]) if kept else {}

    shape = _profile_shape(mean_speed, fit, num_points)
    third = {
        k: _third_phase(p, num_points) if p.triphasic else float("nan") for k, p in patterns.items()
    }
    peaks = _peaks(rollouts, keep)

    success = np.asarray(rollouts.success, bool)
    times = np.asarray(rollouts.movement_time, float)[success]
    if times.size == 0:
        warnings.warn(
            f"no rollout of {n} reached the target within the time limit: movement "
            "time undefined (NaN)",
            EvaluationWarning,
            stacklevel=2,
        )
        notes.append("no successful rollout: movement_time undefined")
        mt, mt_std = float("nan"), float("nan")
    else:
        mt, mt_std = float(times.mean()), float(times.std())
    reach = np.array(
        [
            metrics.reach_time(p, g, target_radius, rollouts.dt)
            for p, g, ok in zip(rollouts.hand_position, rollouts.target, success)
            if ok and target_radius
        ]
    )
    reach_mean = float(reach.mean()) if reach.size else float("nan")
    reach_std = float(reach.std()) if reach.size else float("nan")

    results = dict(
        p_line=p_line,
        v_bell=fit.r2,
        v_bell_fit=dict(
            valid=fit.valid,
            reason=fit.reason,
            v_peak=fit.v_peak,
            mu=fit.mu,
            sigma=fit.sigma,
            onset=fit.onset,
            offset=fit.offset,
            time_unit="normalised",
            threshold=fit.threshold,
            threshold_speed=fit.threshold_speed,
            dip_before=fit.dip_before,
            dip_after=fit.dip_after,
            margin_before=fit.margin_before,
            margin_after=fit.margin_after,
            speed_unit="m/s",
        ),
        v_bell_margin=fit.margin,
        u_triphasic=u_triphasic,
        u_triphasic_pairs=n_pairs,
        u_triphasic_per_pair={k: bool(v) for k, v in pairs.items()},
        u_triphasic_phases=phases,
        u_triphasic_sequence=labels,
        u_triphasic_method="bursts",
        u_triphasic_slopes=(metrics.triphasic_score(slope_pairs) if kept else float("nan")),
        u_triphasic_slopes_per_pair=slope_pairs,
        u_triphasic_rollout_fraction=per_rollout.get("score", float("nan")),
        u_triphasic_rollout_fraction_per_pair=per_rollout.get("pairs", {}),
        u_triphasic_third_phase=third,
        **shape,
        **peaks,
        movement_time=mt,
        movement_time_std=mt_std,
        reach_time=reach_mean,
        reach_time_std=reach_std,
        success_rate=float(success.mean()),
        num_rollouts=n,
        num_kept=kept,
        num_successful=int(success.sum()),
        mean_speed_integral=float(integrals[keep].mean()) if kept else float("nan"),
        notes=notes,
    )
    arrays = dict(
        mean_hand_position=mean_path,
        mean_speed=mean_speed,
        mean_activation=mean_act,
        mean_command=mean_cmd,
        normalised_speed=normalised_speed,
        keep=keep,
        fit=fit,
    )
    return results, arrays


def _write_figures(out_dir, rollouts, arrays, cell, results, title):
    keep = arrays["keep"]
    shown = np.nonzero(keep)[0] if keep.any() else np.arange(rollouts.num_rollouts)
    tolerance = arm_suite.tolerance_for_index(cell["index_of_difficulty"])
    files = {}
    mt = (results["movement_time"], results["movement_time_std"])
    files["hand_paths"] = figures.plot_hand_paths(
        [rollouts.hand_position[i] for i in shown],
        arm_suite.START_HAND,
        np.asarray(arm_suite.EVALUATION_TARGET)[:2],
        os.path.join(out_dir, "hand_paths.png"),
        mean_path=arrays["mean_hand_position"],
        target_radius=tolerance,
        title=f"{title}: p_line R²={_fmt(results['p_line'])}",
        movement_time=mt,
    )
    files["velocity_profiles"] = figures.plot_velocity_profiles(
        arrays["normalised_speed"][shown],
        os.path.join(out_dir, "velocity_profiles.png"),
        mean=arrays["mean_speed"],
        fit=arrays["fit"],
        title=f"{title}: v_bell R²={_fmt(results['v_bell'])}",
        movement_time=mt,
    )
    files["muscle_patterns"] = figures.plot_muscle_patterns(
        arrays["mean_activation"],
        os.path.join(out_dir, "muscle_patterns.png"),
        title=f"{title}: u_triphasic={_fmt(results['u_triphasic'], 0)}",
        movement_time=mt,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", metrics.MetricWarning)
        md, csv_path = table.write_table(
            [
                {
                    **cell,
                    **{
                        k: results[k]
                        for k in (
                            "p_line",
                            "v_bell",
                            "u_triphasic",
                            "u_triphasic_pairs",
                            "movement_time",
                        )
                    },
                }
            ],
            os.path.join(out_dir, "table.md"),
            os.path.join(out_dir, "table.csv"),
        )
    files["table_md"], files["table_csv"] = md, csv_path
    return {k: os.fspath(v) for k, v in files.items()}


def _fmt(value, decimals=2):
    try:
        value = float(value)
    except (TypeError, ValueError):
        return "-"
    return f"{value:.{decimals}f}" if math.isfinite(value) else "-"


def render_video(
    env_name, policy, path, seed=0, deterministic=True, width=None, height=None, max_steps=None
):
    """Renders evaluation rollout 0 (the same episode as `collect_rollouts`' first) to a GIF
    of `arm_suite.render.DEFAULT_WIDTH` x `DEFAULT_HEIGHT` pixels (unless given) at 50 fps,
    each frame labelled with the cell's name and the episode time (s).  Returns the path."""
    from arm_suite import render  # deferred: only videos need Pillow and imageio

    env = arm_suite.load(
        env_name,
        seed=rollouts_lib.rollout_seed(seed, 0),
        evaluation=True,
        observation_mode="flat",
    )
    env.random_state.seed(rollouts_lib.rollout_seed(seed, 0))
    rng = None if deterministic else np.random.default_rng(seed)

    def act(time_step):
        obs = arm_suite.policy_observation(time_step.observation)[None]
        return np.asarray(policy(obs, deterministic=deterministic, rng=rng), np.float64)[0]

    frames = render.render_frames(
        env,
        act,
        num_steps=max_steps,
        width=width or render.DEFAULT_WIDTH,
        height=height or render.DEFAULT_HEIGHT,
        label=env_name,
        every=2,
    )
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    return render.write_video(frames, path, fps=50)


def evaluate_workdir(
    workdir,
    num_rollouts: int = 1000,
    deterministic: bool = True,
    seed: int = 0,
    outlier_factor: float = 1.5,
    greedy_action=None,
    num_points: int = 100,
    video: bool = True,
    progress: bool = True,
    policy_step=None,
    out_dir=None,
) -> Dict:
    """Evaluates the policy saved in `workdir` and writes `<workdir>/evaluation/`.

    Args:
      workdir: a training run directory (policy.npz and config.json, see `agents.workdir`).
      num_rollouts: evaluation rollouts (the paper: 1000).
      deterministic: act with the run's deterministic action (its `greedy_action`: the policy
        mean, or the mean of the executed clipped action); False samples (rng seeded with
        `seed`).
      greedy_action: 'mean' or 'executed_mean' instead of the run's own.
      seed: seeds the rollouts' execution noise (and sampling).
      outlier_factor: Tukey fence width in IQRs for the speed-integral outlier filter.
      num_points: points of normalised time.
      video: also render rollout 0 to rollout.gif (~13 s of software rendering).
      progress: tqdm bar over rollouts.
      policy_step: evaluate the policy snapshot kept at this training step (env steps;
        `agents.policy.snapshot_steps`) instead of the latest policy; written by default to
        `<workdir>/evaluation_policy_<step>/`.
      out_dir: the folder to write, relative to `workdir` (default `evaluation`, or the
        snapshot's folder), e.g. to keep a sampled evaluation beside the deterministic one.

    Returns:
      The metrics dict written to metrics.json, with NaN (not None) for undefined values: env,
      model, requirement, index_of_difficulty, p_line, v_bell (+ v_bell_fit), u_triphasic,
      u_triphasic_pairs (count), u_triphasic_per_pair, u_triphasic_phases, movement_time,
      movement_time_std, success_rate, num_rollouts, num_kept, num_successful, notes, warnings,
      evaluation settings, files.  Degenerate input warns (EvaluationWarning, MetricWarning,
      PreprocessingWarning) and gives NaN, never an exception.

    Raises:
      FileNotFoundError: the workdir holds no policy.
    """
    import agents  # deferred: the policy loader pulls in the agent package

    policy = agents.load_policy(workdir, greedy_action=greedy_action, step=policy_step)
    env_name = policy.env_name
    cell = arm_suite.parse_name(env_name)
    out_dir = os.path.join(os.fspath(workdir), out_dir or evaluation_dir(policy_step))
    os.makedirs(out_dir, exist_ok=True)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rollouts = rollouts_lib.collect_rollouts(
            env_name,
            policy,
            num_rollouts=num_rollouts,
            seed=seed,
            deterministic=deterministic,
            progress=progress,
        )
        results, arrays = evaluate_rollouts(
            rollouts,
            outlier_factor,
            num_points,
            target_radius=arm_suite.tolerance_for_index(cell["index_of_difficulty"]),
        )
    seen = set()
    messages = []
    for w in caught:  # re-emit to the caller, once each, and keep them in metrics.json
        key = (w.category, str(w.message))
        if key in seen:
            continue
        seen.add(key)
        messages.append(f"{w.category.__name__}: {w.message}")
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)

    files = {"rollouts": os.path.join(out_dir, "rollouts.npz")}
    rollouts.save(files["rollouts"])
    files["profiles"] = os.path.join(out_dir, PROFILES_FILE)
    write_profiles(files["profiles"], arrays, rollouts)
    title = env_name
    files.update(_write_figures(out_dir, rollouts, arrays, cell, results, title))
    if video:
        gif = os.path.join(out_dir, "rollout.gif")
        try:
            render_video(env_name, policy, gif, seed=seed, deterministic=deterministic)
            files["video"] = gif
        except Exception as e:  # a missing GL backend must not lose the metrics
            message = f"video not rendered ({type(e).__name__}: {e}); set MUJOCO_GL=egl or osmesa"
            warnings.warn(message, EvaluationWarning, stacklevel=2)
            messages.append(f"EvaluationWarning: {message}")
            results["notes"].append("video not rendered")

    record = dict(
        env=env_name,
        **cell,
        # The run's folder name only: a machine's absolute path would not travel with the files.
        workdir=os.path.basename(os.path.normpath(os.path.abspath(os.fspath(workdir)))),
        policy_steps=int(policy.steps),
        policy_snapshot=policy_step is not None,
        train_seed=policy.seed,
        **results,
        warnings=messages,
        evaluation=dict(
            num_rollouts=int(num_rollouts),
            seed=int(seed),
            deterministic=bool(deterministic),
            greedy_action=policy.greedy_action if deterministic else None,
            outlier_method="tukey",
            outlier_factor=float(outlier_factor),
            num_points=int(num_points),
            time_limit=arm_suite.DEFAULT_TIME_LIMIT,
            dt=rollouts.dt,
            start=list(arm_suite.START_HAND),
            target=list(arm_suite.EVALUATION_TARGET),
            p_line_reading=(
                "arc_length: straight movement START_HAND -> the cell's tolerance disc "
                "around EVALUATION_TARGET (x, y), matched by the fraction of path length"
            ),
            u_triphasic_reading="bursts (metrics.phase_changes)",
            movement_time_over="all successful rollouts",
        ),
        files=files,
    )
    files["metrics"] = os.path.join(out_dir, "metrics.json")
    # The file names relative to the run's folder: a machine's absolute paths would not travel
    # with the files (the returned record keeps the paths as written).
    saved = dict(
        record,
        files={k: os.path.relpath(os.fspath(v), os.fspath(workdir)) for k, v in files.items()},
    )
    write_json_atomic(files["metrics"], _strict_json(saved), allow_nan=False)
    return record


def _define_flags():
    """Defines the CLI flags on absl's global FLAGS, skipping names another module (e.g.
    agents.train's --seed, --workdir, --progress) already defined with the same meaning."""
    from absl import flags

    definitions = (
        (flags.DEFINE_string, "workdir", None, "training run directory with policy.npz"),
        (flags.DEFINE_integer, "rollouts", 1000, "evaluation rollouts"),
        (flags.DEFINE_bool, "sample", False, "sample actions instead of the deterministic one"),
        (
            lambda name, default, help_text: flags.DEFINE_enum(
                name, default, list(GREEDY_ACTIONS), help_text
            ),
            "greedy_action",
            None,
            "the deterministic action, instead of the run's own greedy_action",
        ),
        (flags.DEFINE_integer, "seed", 0, "seed of the rollouts (execution noise, sampling)"),
        (flags.DEFINE_bool, "video", True, "render rollout.gif (--novideo to skip)"),
        (flags.DEFINE_bool, "progress", True, "show a progress bar"),
        (flags.DEFINE_float, "outlier_factor", 1.5, "Tukey fence width in IQRs"),
        (flags.DEFINE_integer, "points", 100, "points of normalised time"),
        (
            flags.DEFINE_integer,
            "policy_step",
            None,
            "evaluate the policy snapshot of this training step (runs trained with "
            "--set snapshot_every=N) instead of the latest policy",
        ),
        (
            flags.DEFINE_string,
            "out",
            None,
            "output folder relative to --workdir (default: evaluation, or "
            "evaluation_policy_<step> for a snapshot)",
        ),
    )
    for define, name, default, help_text in definitions:
        if name not in flags.FLAGS:
            define(name, default, help_text)
    return flags.FLAGS


def main(argv=None):
    """Console entry point (`arm-evaluate`, `python -m analysis.evaluate`)."""
    from absl import app
    from agents import cli

    FLAGS = _define_flags()

    def body():
        if not FLAGS.workdir:
            raise app.UsageError("--workdir is required")
        workdir = FLAGS.workdir
        seed = 0 if FLAGS.seed is None else FLAGS.seed
        record = evaluate_workdir(
            workdir,
            num_rollouts=FLAGS.rollouts,
            deterministic=not FLAGS.sample,
            seed=seed,
            outlier_factor=FLAGS.outlier_factor,
            num_points=FLAGS.points,
            video=FLAGS.video,
            progress=FLAGS.progress,
            greedy_action=FLAGS.greedy_action,
            policy_step=FLAGS.policy_step,
            out_dir=FLAGS.out,
        )
        out_dir = os.path.join(workdir, FLAGS.out or evaluation_dir(FLAGS.policy_step))
        print(
            f"wrote {out_dir}/: "
            + ", ".join(sorted(os.path.basename(p) for p in record["files"].values()))
        )
        print(
            json.dumps(
                _strict_json(
                    {
                        k: record[k]
                        for k in (
                            "env",
                            "p_line",
                            "v_bell",
                            "u_triphasic",
                            "u_triphasic_pairs",
                            "movement_time",
                            "success_rate",
                            "num_rollouts",
                            "num_kept",
                        )
                    }
                )
            )
        )

    cli.run(__name__, _define_flags, body, (FileNotFoundError, ValueError), argv)


if __name__ == "__main__":
    main()
