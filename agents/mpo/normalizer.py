"""Running observation mean/std with Tonic's MeanStd semantics (numpy, host side).

`record()` only accumulates; the exported `mean`/`std` (what the networks see) change only on
`update()`, which Tonic calls once after every update round. Before the first update the
statistics are mean 0, std 1 (identity normalisation).
"""

import numpy as np


class MeanStd:
    """Running mean/std over a stream of observation vectors (obs_dim,).

    Sums are kept in float64 (a float32 sum over 1e6 steps would lose precision); `mean` and
    `std` are exported as float32. std = max(sqrt(E[x^2] - E[x]^2), std_floor).
    """

    def __init__(self, shape, std_floor: float = 0.01):
        self.shape = (int(shape),) if np.isscalar(shape) else tuple(int(d) for d in shape)
        self.std_floor = float(std_floor)
        self.count = 0
        self._mean = np.zeros(self.shape, np.float64)
        self._mean_sq = np.zeros(self.shape, np.float64)
        self._reset_new()
        self.mean = np.zeros(self.shape, np.float32)
        self.std = np.ones(self.shape, np.float32)

    def _reset_new(self):
        self.new_count = 0
        self.new_sum = np.zeros(self.shape, np.float64)
        self.new_sum_sq = np.zeros(self.shape, np.float64)

    def record(self, values):
        """Accumulate a batch of observations (N, *shape) or one observation (*shape)."""
        values = np.asarray(values, np.float64).reshape((-1,) + self.shape)
        self.new_sum += values.sum(axis=0)
        self.new_sum_sq += np.square(values).sum(axis=0)
        self.new_count += values.shape[0]

    def update(self):
        """Fold the recorded values into the statistics and refresh `mean`/`std`.

        A no-op when nothing was recorded since the last update.
        """
        if self.new_count == 0:
            return
        total = self.count + self.new_count
        w_old, w_new = self.count / total, self.new_count / total
        self._mean = w_old * self._mean + w_new * self.new_sum / self.new_count
        self._mean_sq = w_old * self._mean_sq + w_new * self.new_sum_sq / self.new_count
        self.count = total
        self._reset_new()
        var = np.maximum(self._mean_sq - np.square(self._mean), 0.0)
        self.mean = self._mean.astype(np.float32)
        self.std = np.maximum(np.sqrt(var), self.std_floor).astype(np.float32)

    def __call__(self, obs):
        """Normalise obs (..., *shape) with the exported statistics."""
        return (np.asarray(obs, np.float32) - self.mean) / self.std

    def state_dict(self) -> dict:
        """Plain numpy/python values, enough to resume exactly (pending records included)."""
        return {
            "count": np.int64(self.count),
            "mean_acc": self._mean.copy(),
            "mean_sq_acc": self._mean_sq.copy(),
            "new_count": np.int64(self.new_count),
            "new_sum": self.new_sum.copy(),
            "new_sum_sq": self.new_sum_sq.copy(),
            "mean": self.mean.copy(),
            "std": self.std.copy(),
            "std_floor": np.float64(self.std_floor),
        }

    def load_state_dict(self, state: dict):
        mean = np.asarray(state["mean"], np.float32)
        if mean.shape != self.shape:
            raise ValueError(
                f"normaliser shape mismatch: checkpoint {mean.shape}, expected {self.shape}"
            )
        self.count = int(state["count"])
        self._mean = np.asarray(state["mean_acc"], np.float64).copy()
        self._mean_sq = np.asarray(state["mean_sq_acc"], np.float64).copy()
        self.new_count = int(state["new_count"])
        self.new_sum = np.asarray(state["new_sum"], np.float64).copy()
        self.new_sum_sq = np.asarray(state["new_sum_sq"], np.float64).copy()
        self.mean = mean.copy()
        self.std = np.asarray(state["std"], np.float32).copy()
        self.std_floor = float(state["std_floor"])
