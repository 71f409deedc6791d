"""Differential extrinsic plasticity (DEP, Der & Martius 2015) as used by DEP-RL, in numpy.

The controller runs on the acting path for ``W`` parallel environments at once: every state
array has a leading environment axis ``W`` and each environment has its own controller
matrix, bias, buffers and input range (as DEP-RL keeps one matrix per parallel environment).
All environments step together, so the step count is shared.

One step, for the rescaled per-muscle lengths ``x_t`` (the newest smoothed input is
``s_t``; ``s_t = s_{t-1} + (x_t - s_{t-1}) / s4avg``, ``s_0 = x_0``):

* velocities ``chi_j = s_{t-j+1} - s_{t-j}`` (``chi_1`` is the newest) and
  ``v_j = s_{t-j+1-time_dist} - s_{t-j-time_dist}`` (the velocity ``time_dist`` steps
  earlier);
* ``C_t = sum_{j=2}^{min(t - time_dist, tau) - 1} (M chi_j) v_j^T`` with the model matrix
  ``M = -I``. This is DEP-RL's ``_compute_C`` index range exactly: the newest velocity
  (``j = 1``) is skipped (one step of sensor delay) and there are at most ``tau - 2`` terms;
  the sum is recomputed from the buffer each step (no recency weighting);
* learning starts once more than ``2 + time_dist`` inputs are buffered (DEP-RL's condition);
  before that ``C`` stays zero and the output is ``tanh(h) = 0``;
* ``normalization='rows'`` (DEP-RL's ``'independent'``) scales each row of ``C`` to norm
  ``kappa`` (the row norms of the response ``R = C M^T`` equal those of ``C`` for
  ``M = -I``); ``'global'`` scales the whole per-environment matrix to Frobenius norm
  ``kappa`` (DEP-RL takes the norm over all environments together; here it is per
  environment); ``'none'`` leaves ``C`` as it is. Zero rows stay zero;
* bias, only on learning steps as in DEP-RL:
  ``h <- h - clip(bias_rate * y_{t-1}, -0.05, 0.05) - 0.001 * h``;
* output ``y_t = tanh(kappa * q / |q| + h)`` with ``q = C_norm s_t``; ``q / |q|`` is taken
  as 0 where ``|q| = 0`` (DEP-RL adds 1e-32 to the norm, which gives the same).

Input: per-muscle lengths ``l``, rescaled to ``x = 2 (l - min) / (max - min + eps) - 1``
with a running per-environment, per-muscle min/max kept over the controller's whole life;
the newest length is folded into min/max before rescaling, so ``x`` is in ``[-1, 1)``.
DEP-RL uses ``eps = 0.1`` in sensor units (``input_range_eps``). Optionally
``force_scale * (f - fmin) / (fmax - fmin + eps)`` of the muscle force is added, as in
DEP-RL's ``muscle_states``. Non-finite entries do not update min/max and are replaced by the
previous smoothed value.

DEP is never reset between episodes (DEP-RL does not): there is deliberately no
``reset_episode``; the only way to start afresh is a new :class:`DEP`. It must be stepped on
every environment step, also when the policy acts (DEP-RL: "important for DEP to keep
learning"), so that its buffers hold the real trajectory; :class:`DEPSchedule` decides where
its output is used.

DEP output is in ``[-1, 1]`` (agent space); map it to muscle commands with
``agents.to_env_action`` like a policy action.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping

import numpy as np

__all__ = ["DEPConfig", "DEP", "DEPSchedule"]

_BIAS_CLIP = 0.05
_BIAS_DECAY = 0.001
_NORMALIZATIONS = ("rows", "global", "none")


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


@dataclasses.dataclass(frozen=True)
class DEPConfig:
    """DEP hyper-parameters (defaults: the study's, see reference section 3).

    kappa: gain; rows of C are normalised to norm kappa and the unit vector q/|q| is scaled
        by kappa inside the tanh.
    tau: lags summed into C (DEP-RL's range ``2 .. tau-1``, so at most tau-2 terms).
    time_dist: delay in steps between the two velocities of each outer product.
    bias_rate: rate of the bias update (0 keeps the bias at 0).
    s4avg: input smoothing; EMA weight 1/s4avg (1 = no smoothing).
    buffer_size: FIFO length; must be >= tau + time_dist so every lag C needs is kept.
    normalization: 'rows' (DEP-RL's 'independent'), 'global' or 'none'.
    intervention_proba, intervention_length: stochastic switching (DEPSchedule).
    input_range_eps: added to (max - min) when rescaling the input (sensor units).
    force_scale: weight of the rescaled muscle force added to the input (0 = lengths only).
    """

    kappa: float = 100.0
    tau: int = 20
    time_dist: int = 5
    bias_rate: float = 2e-5
    s4avg: float = 2.0
    buffer_size: int = 200
    normalization: str = "rows"
    intervention_proba: float = 0.01
    intervention_length: int = 20
    input_range_eps: float = 1e-3
    force_scale: float = 0.0

    def __post_init__(self):
        def positive(name):
            value = getattr(self, name)
            if not (
                isinstance(value, (int, float, np.number)) and math.isfinite(value) and value > 0
            ):
                raise ValueError(f"DEPConfig.{name} must be a finite number > 0, got {value!r}")

        positive("kappa")
        positive("input_range_eps")
        if not (_is_int(self.tau) and self.tau >= 3):
            raise ValueError(
                f"DEPConfig.tau must be an integer >= 3 (C sums lags 2..tau-1), got {self.tau!r}"
            )
        if not (_is_int(self.time_dist) and self.time_dist >= 0):
            raise ValueError(f"DEPConfig.time_dist must be an integer >= 0, got {self.time_dist!r}")
        if not (_is_int(self.buffer_size) and self.buffer_size >= self.tau + self.time_dist):
            raise ValueError(
                f"DEPConfig.buffer_size must be an integer >= tau + time_dist = "
                f"{self.tau + self.time_dist}, got {self.buffer_size!r}"
            )
        if not (
            isinstance(self.s4avg, (int, float, np.number))
            and math.isfinite(self.s4avg)
            and self.s4avg >= 1
        ):
            raise ValueError(
                f"DEPConfig.s4avg must be a finite number >= 1 (1 = no "
                f"smoothing), got {self.s4avg!r}"
            )
        for name in ("bias_rate", "force_scale"):
            value = getattr(self, name)
            if not (
                isinstance(value, (int, float, np.number)) and math.isfinite(value) and value >= 0
            ):
                raise ValueError(f"DEPConfig.{name} must be a finite number >= 0, got {value!r}")
        if self.normalization not in _NORMALIZATIONS:
            raise ValueError(
                f"DEPConfig.normalization must be one of {_NORMALIZATIONS}, "
                f"got {self.normalization!r}"
            )
        p = self.intervention_proba
        if not (isinstance(p, (int, float, np.number)) and 0.0 <= p <= 1.0):
            raise ValueError(f"DEPConfig.intervention_proba must be in [0, 1], got {p!r}")
        if not (_is_int(self.intervention_length) and self.intervention_length >= 1):
            raise ValueError(
                f"DEPConfig.intervention_length must be an integer >= 1, "
                f"got {self.intervention_length!r}"
            )


class DEP:
    """Vectorised DEP controller for ``num_envs`` environments with ``num_inputs`` muscles.

    ``step(lengths (W, n)) -> (W, n) float32`` in [-1, 1]. The whole state is in
    :meth:`state_dict` (numpy arrays, float64 internally).
    """

    _STATE_KEYS = (
        "C",
        "C_norm",
        "bias",
        "smoothed",
        "inputs",
        "outputs",
        "length_min",
        "length_max",
        "force_min",
        "force_max",
        "step_count",
    )

    def __init__(self, config: DEPConfig = DEPConfig(), num_envs: int = 1, num_inputs: int = 6):
        if not isinstance(config, DEPConfig):
            raise TypeError(f"config must be a DEPConfig, got {type(config).__name__}")
        if not (_is_int(num_envs) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if not (_is_int(num_inputs) and num_inputs >= 1):
            raise ValueError(f"num_inputs must be an integer >= 1, got {num_inputs!r}")
        self.config = config
        self.num_envs = int(num_envs)
        self.num_inputs = int(num_inputs)
        w, n, b = self.num_envs, self.num_inputs, config.buffer_size
        self.C = np.zeros((w, n, n))
        self.C_norm = np.zeros((w, n, n))
        self.bias = np.zeros((w, n))
        self.smoothed = np.zeros((w, n))
        # FIFO ring buffers: the entry of step k lives in slot k % buffer_size.
        self.inputs = np.zeros((w, b, n))
        self.outputs = np.zeros((w, b, n))
        self.length_min = np.full((w, n), np.inf)
        self.length_max = np.full((w, n), -np.inf)
        self.force_min = np.full((w, n), np.inf)
        self.force_max = np.full((w, n), -np.inf)
        self.step_count = 0

    # ------------------------------------------------------------------ input
    @staticmethod
    def _update_range(values, lo, hi):
        ok = np.isfinite(values).all(axis=-1, keepdims=True)
        np.minimum(lo, np.where(ok, values, np.inf), out=lo)
        np.maximum(hi, np.where(ok, values, -np.inf), out=hi)

    def _rescale(self, lengths, forces):
        eps = self.config.input_range_eps
        self._update_range(lengths, self.length_min, self.length_max)
        x = 2.0 * (lengths - self.length_min) / (self.length_max - self.length_min + eps) - 1.0
        if self.config.force_scale > 0:
            self._update_range(forces, self.force_min, self.force_max)
            x = x + self.config.force_scale * (
                (forces - self.force_min) / (self.force_max - self.force_min + eps)
            )
        return x

    def _check(self, name, array):
        array = np.asarray(array, dtype=np.float64)
        if array.shape != (self.num_envs, self.num_inputs):
            raise ValueError(
                f"{name} must have shape (num_envs, num_inputs) = "
                f"{(self.num_envs, self.num_inputs)}, got {array.shape}"
            )
        return array

    # ------------------------------------------------------------------- step
    def step(self, lengths, forces=None) -> np.ndarray:
        """One DEP step for all environments; returns actions (W, n) float32 in [-1, 1]."""
        cfg = self.config
        lengths = self._check("lengths", lengths)
        if cfg.force_scale > 0:
            if forces is None:
                raise ValueError(
                    "DEPConfig.force_scale > 0 needs forces (W, n); pass forces "
                    "or set force_scale=0"
                )
            forces = self._check("forces", forces)
        t = self.step_count
        size = cfg.buffer_size

        with np.errstate(invalid="ignore"):
            x = self._rescale(lengths, forces)
        x = np.where(np.isfinite(x), x, self.smoothed)
        if cfg.s4avg > 1 and t > 0:
            self.smoothed = self.smoothed + (x - self.smoothed) / cfg.s4avg
        else:
            self.smoothed = x
        self.inputs[:, t % size] = self.smoothed

        if min(t + 1, size) > 2 + cfg.time_dist:
            self._learn(t)

        q = np.matmul(self.C_norm, self.smoothed[:, :, None])[:, :, 0]
        q_len = np.sqrt(np.square(q).sum(axis=-1, keepdims=True))
        q_unit = np.divide(q, q_len, out=np.zeros_like(q), where=q_len > 0)
        y = np.tanh(cfg.kappa * q_unit + self.bias)  # |tanh| <= 1 already (DEP-RL clips too)
        self.outputs[:, t % size] = y
        self.step_count = t + 1
        return y.astype(np.float32)

    def _learn(self, t):
        cfg = self.config
        size, td = cfg.buffer_size, cfg.time_dist
        stop = min(t - td, cfg.tau)  # lags j = 2 .. stop-1, as in DEP-RL
        if stop > 2:
            # One gather of the inputs s_k, k = t-stop+1-td .. t-1, then velocities
            # D_k = s_k - s_{k-1}: chi_j = D_{t-j+1} and v_j = D_{t-j+1-td}.
            window = self.inputs[:, np.arange(t - stop + 1 - td, t) % size]
            vel = np.diff(window, axis=1)  # (W, stop-2+td, n)
            chi, v = vel[:, td:], vel[:, : stop - 2]
            self.C = -np.matmul(chi.transpose(0, 2, 1), v)  # M = -I
        else:
            self.C = np.zeros_like(self.C)
        if cfg.normalization == "rows":
            norm = np.sqrt(np.square(self.C).sum(axis=-1, keepdims=True))
        elif cfg.normalization == "global":
            norm = np.sqrt(np.square(self.C).sum(axis=(-2, -1), keepdims=True))
        else:
            norm = None
        if norm is None:
            self.C_norm = self.C.copy()
        else:
            factor = np.divide(cfg.kappa, norm, out=np.zeros_like(norm), where=norm > 0)
            self.C_norm = self.C * factor
        y_prev = self.outputs[:, (t - 1) % size]
        step = np.minimum(np.maximum(cfg.bias_rate * y_prev, -_BIAS_CLIP), _BIAS_CLIP)
        self.bias = self.bias - (step + _BIAS_DECAY * self.bias)

    # ------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict:
        """The whole controller state as numpy arrays (copies)."""
        state = {k: np.array(getattr(self, k), copy=True) for k in self._STATE_KEYS}
        state["step_count"] = np.asarray(self.step_count, dtype=np.int64)
        return state

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        missing = [k for k in self._STATE_KEYS if k not in state]
        if missing:
            raise ValueError(f"DEP state is missing {missing}; expected keys {self._STATE_KEYS}")
        for key in self._STATE_KEYS:
            if key == "step_count":
                continue
            value = np.asarray(state[key], dtype=np.float64)
            expected = getattr(self, key).shape
            if value.shape != expected:
                raise ValueError(
                    f"DEP state {key!r} has shape {value.shape}, this controller "
                    f"(num_envs={self.num_envs}, num_inputs={self.num_inputs}, "
                    f"buffer_size={self.config.buffer_size}) needs {expected}"
                )
            setattr(self, key, value.copy())
        self.step_count = int(state["step_count"])


class DEPSchedule:
    """Which environments DEP drives on each step (DEP-RL's stochastic switching).

    ``step(total_steps, evaluation=False) -> (W,) bool`` (True: use the DEP action), where
    ``total_steps`` counts the environment steps taken so far by all environments together
    (Tonic's counter, before this step):

    * ``total_steps < steps_before_batches``: DEP acts in every (non-evaluation) env;
    * afterwards each env is in a policy phase or an intervention. On a policy step the policy
      acts and, with probability ``intervention_proba``, an intervention is triggered: the
      next ``intervention_length`` steps of that env are DEP steps, then the policy acts
      again (and can trigger the next one). The long-run DEP fraction is ``pL / (1 + pL)``
      (1/6 for 0.01 and 20). Right after the warm-up every env starts in a policy phase.
    * ``evaluation`` (a bool or a (W,) bool mask): those envs never use DEP and their
      switching state is left untouched (DEP-RL's greedy episodes).
    """

    def __init__(
        self,
        config: DEPConfig,
        steps_before_batches: int,
        rng: np.random.Generator | None = None,
        num_envs: int = 1,
    ):
        if not isinstance(config, DEPConfig):
            raise TypeError(f"config must be a DEPConfig, got {type(config).__name__}")
        if not (_is_int(steps_before_batches) and steps_before_batches >= 0):
            raise ValueError(
                f"steps_before_batches must be an integer >= 0, got {steps_before_batches!r}"
            )
        if not (_is_int(num_envs) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.config = config
        self.steps_before_batches = int(steps_before_batches)
        self.num_envs = int(num_envs)
        self.rng = rng if rng is not None else np.random.default_rng()
        # Steps since the last trigger; > intervention_length means "policy phase".
        self.since_switch = np.full(self.num_envs, config.intervention_length + 1, np.int64)

    def step(self, total_steps: int, evaluation=False) -> np.ndarray:
        evaluation = np.broadcast_to(np.asarray(evaluation, dtype=bool), (self.num_envs,))
        training = ~evaluation
        if total_steps < self.steps_before_batches:
            self.since_switch += training
            return training.copy()
        intervening = self.since_switch <= self.config.intervention_length
        trigger = self.rng.random(self.num_envs) < self.config.intervention_proba
        trigger &= ~intervening & training
        self.since_switch[trigger] = 0
        self.since_switch += training
        return intervening & training

    def state_dict(self) -> dict:
        """Switching state (the rng is the caller's and is not included)."""
        return {"since_switch": self.since_switch.copy()}

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        value = np.asarray(state["since_switch"], dtype=np.int64)
        if value.shape != (self.num_envs,):
            raise ValueError(
                f"since_switch has shape {value.shape}, this schedule needs ({self.num_envs},)"
            )
        self.since_switch = value.copy()
