"""Ring-buffer replay for W parallel environments with n-step returns (numpy, float32).

Layout: ``rows = capacity // num_envs`` time rows, each holding one transition per
environment (``(rows, W, ...)`` arrays), so one :meth:`Replay.add` writes one row without a
Python loop and an n-step window simply walks down one environment's column. The effective
capacity is ``rows * num_envs`` transitions; when full, the oldest row is overwritten.
Storage is allocated on the first add (``np.zeros``, so pages are committed only as they are
written).

n-step targets, for a sampled transition at time k of one environment: the window is
``k, k+1, ..., k+m-1`` with ``m = n`` or, if the episode ends (terminated or truncated) at
step ``k+j`` with ``j < n``, ``m = j + 1``; it never crosses into the next episode.

* ``reward = sum_{i<m} gamma^i r_{k+i}``
* ``discount = 0`` if step ``k+m-1`` terminated, else ``gamma^m``
* ``next_observation = next_obs_{k+m-1}``: the caller must store the real last observation
  of an episode as ``next_obs`` (not the reset observation), so truncated windows bootstrap
  from the right state.

A window that is not complete yet (fewer than n steps recorded after k, episode not ended) is
not sampled. With n = 1 a batch is the plain transition with discount gamma * (1 - terminated).
Sampling is uniform with replacement over the sampleable transitions.

Hindsight relabelling (`goal_space` and `hindsight_fraction` > 0; `agents.hindsight`): each
sampled transition is, with that probability, re-scored for a goal its episode achieves at a
later step (at most `horizon` steps ahead, never past the episode's end) where that goal's
success test holds; its observations carry the new goal, its window is cut at the first
success for it. Transitions whose episode achieves no such goal keep their own. Whether each
step's achieved goal is a candidate is computed once, at `add` (and on load: it is not part
of the checkpoint).
"""

from __future__ import annotations

from typing import Mapping, Optional

import numpy as np

from agents import hindsight

__all__ = ["Replay"]

_FIELDS = ("observation", "action", "reward", "next_observation", "terminated", "done")


class Replay:
    def __init__(
        self,
        capacity: int = 1_000_000,
        n_step: int = 1,
        discount: float = 0.99,
        obs_dim: int | None = None,
        act_dim: int = 6,
        num_envs: int = 1,
        seed: int | None = None,
        goal_space: Optional[hindsight.GoalSpace] = None,
        hindsight_fraction: float = 0.0,
        horizon: Optional[int] = None,
    ):
        for name, value, low in (
            ("capacity", capacity, 1),
            ("n_step", n_step, 1),
            ("act_dim", act_dim, 1),
            ("num_envs", num_envs, 1),
        ):
            if not (
                isinstance(value, (int, np.integer))
                and not isinstance(value, bool)
                and value >= low
            ):
                raise ValueError(f"Replay {name} must be an integer >= {low}, got {value!r}")
        if obs_dim is None or not (isinstance(obs_dim, (int, np.integer)) and obs_dim >= 1):
            raise ValueError(f"Replay obs_dim must be an integer >= 1, got {obs_dim!r}")
        if not 0.0 <= float(discount) <= 1.0:
            raise ValueError(f"Replay discount must be in [0, 1], got {discount!r}")
        rows = int(capacity) // int(num_envs)
        if rows < n_step:
            raise ValueError(
                f"Replay capacity // num_envs = {rows} rows must be >= n_step = "
                f"{n_step}; raise capacity to at least {n_step * num_envs}"
            )
        if not 0.0 <= float(hindsight_fraction) <= 1.0:
            raise ValueError(
                f"Replay hindsight_fraction must be in [0, 1], got {hindsight_fraction!r}"
            )
        if hindsight_fraction > 0 and (
            goal_space is None or not (isinstance(horizon, (int, np.integer)) and horizon >= 1)
        ):
            raise ValueError(
                "Replay hindsight_fraction > 0 needs a goal_space and a horizon (the most "
                f"steps an episode lasts, an integer >= 1); got {goal_space!r}, {horizon!r}"
            )
        self.goal_space = goal_space if hindsight_fraction > 0 else None
        self.hindsight_fraction = float(hindsight_fraction)
        self.horizon = int(horizon) if self.goal_space is not None else None
        self.capacity = rows * int(num_envs)
        self.rows = rows
        self.n_step = int(n_step)
        self.gamma = float(discount)
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.num_envs = int(num_envs)
        self.rng = np.random.default_rng(seed)
        self._gammas = self.gamma ** np.arange(self.n_step + 1, dtype=np.float64)
        self.total_rows = 0  # rows ever added; the row of time k is k % rows
        self._data: dict[str, np.ndarray] | None = None

    # ---------------------------------------------------------------- storage
    def _allocate(self):
        r, w = self.rows, self.num_envs
        self._data = {
            "observation": np.zeros((r, w, self.obs_dim), np.float32),
            "action": np.zeros((r, w, self.act_dim), np.float32),
            "reward": np.zeros((r, w), np.float32),
            "next_observation": np.zeros((r, w, self.obs_dim), np.float32),
            "terminated": np.zeros((r, w), bool),
            "done": np.zeros((r, w), bool),
        }
        if self.goal_space is not None:
            # Per step: bit 0 episode end (done), bit 1 a relabelling candidate; one array so
            # that the look-ahead of `_relabel` is one gather.
            self._data["lookahead"] = np.zeros((r, w), np.uint8)

    def add(self, obs, action, reward, next_obs, terminated, truncated) -> None:
        """Add one step of all W environments (obs (W, d), action (W, a), reward (W,), ...)."""
        w = self.num_envs
        shapes = {
            "obs": (w, self.obs_dim),
            "action": (w, self.act_dim),
            "reward": (w,),
            "next_obs": (w, self.obs_dim),
            "terminated": (w,),
            "truncated": (w,),
        }
        given = {
            "obs": obs,
            "action": action,
            "reward": reward,
            "next_obs": next_obs,
            "terminated": terminated,
            "truncated": truncated,
        }
        for name, value in given.items():
            shape = np.shape(value)
            if shape != shapes[name]:
                raise ValueError(f"Replay.add: {name} must have shape {shapes[name]}, got {shape}")
        if self._data is None:
            self._allocate()
        d = self._data
        row = self.total_rows % self.rows
        term = np.asarray(terminated, dtype=bool)
        d["observation"][row] = obs
        d["action"][row] = action
        d["reward"][row] = reward
        d["next_observation"][row] = next_obs
        d["terminated"][row] = term
        d["done"][row] = term | np.asarray(truncated, dtype=bool)
        if self.goal_space is not None:
            d["lookahead"][row] = self._lookahead(d["done"][row], d["next_observation"][row])
        self.total_rows += 1

    def _lookahead(self, done, next_observation):
        """`lookahead` bytes of steps (..., W): bit 0 done, bit 1 a relabelling candidate."""
        achievable = self.goal_space.achievable(next_observation.reshape(-1, self.obs_dim))
        return done | (achievable.reshape(done.shape) << 1)

    def __len__(self) -> int:
        return min(self.total_rows, self.rows) * self.num_envs

    # --------------------------------------------------------------- sampling
    def _sampleable(self):
        """(first_time, n_main, tail_times, tail_envs): complete windows, as logical times."""
        t = self.total_rows
        start = max(0, t - self.rows)
        tail_start = max(start, t - self.n_step + 1)
        n_main = (tail_start - start) * self.num_envs
        if tail_start >= t:
            return start, n_main, np.empty(0, np.int64), np.empty(0, np.int64)
        times = np.arange(tail_start, t)
        done = self._data["done"][times % self.rows]  # (tail, W)
        # closed[i, w]: an episode end at or after tail time i (within the recorded steps).
        closed = np.logical_or.accumulate(done[::-1], axis=0)[::-1]
        ti, ei = np.nonzero(closed)
        return start, n_main, times[ti], ei

    def num_sampleable(self) -> int:
        if self._data is None:
            return 0
        _, n_main, tail_times, _ = self._sampleable()
        return n_main + tail_times.size

    def _indices(self, count):
        if self._data is None:
            raise ValueError("Replay.sample: the buffer is empty; add transitions first")
        start, n_main, tail_times, tail_envs = self._sampleable()
        total = n_main + tail_times.size
        if total == 0:
            raise ValueError(
                f"Replay.sample: no complete {self.n_step}-step window yet "
                f"({len(self)} transitions stored)"
            )
        u = self.rng.integers(0, total, size=count)
        in_main = u < n_main
        times = np.where(in_main, start + u // self.num_envs, 0)
        envs = np.where(in_main, u % self.num_envs, 0)
        if tail_times.size:
            j = np.where(in_main, 0, u - n_main)
            times = np.where(in_main, times, tail_times[j])
            envs = np.where(in_main, envs, tail_envs[j])
        return times, envs

    def _gather(self, times, envs):
        d, n = self._data, self.n_step
        rows0 = times % self.rows
        batch = {"observation": d["observation"][rows0, envs], "action": d["action"][rows0, envs]}
        if n == 1:
            term = d["terminated"][rows0, envs]
            batch["reward"] = d["reward"][rows0, envs]
            batch["discount"] = np.where(term, 0.0, self.gamma).astype(np.float32)
            batch["next_observation"] = d["next_observation"][rows0, envs]
            return self._relabel(batch, times, envs)
        rows = (times[:, None] + np.arange(n)) % self.rows  # (B, n)
        e = envs[:, None]
        done = d["done"][rows, e]
        # step i is in the window if no episode end occurred at steps 0..i-1
        included = np.ones_like(done)
        included[:, 1:] = ~np.logical_or.accumulate(done[:, :-1], axis=1)
        rewards = np.where(included, d["reward"][rows, e], 0.0)
        batch["reward"] = (rewards @ self._gammas[:n]).astype(np.float32)
        m = included.sum(axis=1)
        last = rows[np.arange(rows.shape[0]), m - 1]
        term = d["terminated"][last, envs]
        batch["discount"] = np.where(term, 0.0, self._gammas[m]).astype(np.float32)
        batch["next_observation"] = d["next_observation"][last, envs]
        return self._relabel(batch, times, envs)

    def _relabel(self, batch, times, envs):
        """Hindsight relabelling of a hindsight_fraction share of `batch` (in place)."""
        if self.goal_space is None:
            return batch  # no random draw: without relabelling the sample stream is unchanged
        d, space = self._data, self.goal_space
        pick = np.flatnonzero(self.rng.random(times.size) < self.hindsight_fraction)
        if pick.size == 0:
            return batch
        t, e = times[pick], envs[pick][:, None]
        # Steps k, k+1, ... as indices into the raveled (rows * W,) arrays; int32 (rows * W is
        # the replay's capacity) halves the look-ahead's memory traffic.
        offsets = np.arange(self.horizon, dtype=np.int32)
        rows = (t % self.rows).astype(np.int32)[:, None] + offsets
        rows = np.where(rows >= self.rows, rows - self.rows, rows)
        flat = rows * np.int32(self.num_envs) + e.astype(np.int32)
        look = d["lookahead"].ravel().take(flat)
        # A step is in k's episode if it has been recorded and no episode end came before it.
        valid = offsets < (self.total_rows - t)[:, None]
        valid[:, 1:] &= np.cumsum(look[:, :-1] & 1, axis=1, dtype=np.int32) == 0
        index, found = hindsight.choose_future(valid & (look >= 2), self.rng)
        pick, t, e = pick[found], t[found], e[found]
        if pick.size == 0:
            return batch
        goal_rows = rows[found, index[found]]
        goal = d["next_observation"][goal_rows, e[:, 0]][:, space.achieved]
        window = (t[:, None] + np.arange(self.n_step)) % self.rows
        next_obs = d["next_observation"][window, e]  # (b, n, d)
        reward, discount, last = hindsight.rescore_windows(
            space,
            goal,
            d["reward"][window, e],
            d["terminated"][window, e],
            d["done"][window, e],
            next_obs,
            self._gammas,
        )
        observation = batch["observation"][pick]
        observation[:, space.goal] = goal
        chosen_next = next_obs[np.arange(pick.size), last]
        chosen_next[:, space.goal] = goal
        batch["observation"][pick] = observation
        batch["next_observation"][pick] = chosen_next
        batch["reward"][pick] = reward
        batch["discount"][pick] = discount
        return batch

    def sample(self, batch_size: int) -> dict:
        """Batch dict: observation (B, d), action (B, a), reward (B,), discount (B,),
        next_observation (B, d), all float32."""
        return self._gather(*self._indices(int(batch_size)))

    def sample_many(self, iterations: int, batch_size: int) -> dict:
        """``iterations`` independent batches stacked on a leading axis: (iterations, B, ...)."""
        iterations, batch_size = int(iterations), int(batch_size)
        batch = self._gather(*self._indices(iterations * batch_size))
        return {k: v.reshape((iterations, batch_size) + v.shape[1:]) for k, v in batch.items()}

    # ------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict:
        """Filled rows only (in storage order) plus the add counter; the rng is not saved."""
        state = {
            "total_rows": np.asarray(self.total_rows, np.int64),
            "shape": np.asarray(
                [self.rows, self.num_envs, self.obs_dim, self.act_dim, self.n_step], np.int64
            ),
        }
        filled = min(self.total_rows, self.rows)
        for key in _FIELDS:
            if self._data is None:
                continue
            state[key] = self._data[key][:filled].copy()
        return state

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        shape = tuple(int(s) for s in np.asarray(state["shape"]))
        mine = (self.rows, self.num_envs, self.obs_dim, self.act_dim, self.n_step)
        if shape[:4] != mine[:4]:
            raise ValueError(
                f"Replay state has (rows, num_envs, obs_dim, act_dim) = "
                f"{shape[:4]}, this buffer has {mine[:4]}"
            )
        total = int(state["total_rows"])
        self.total_rows = total
        if total == 0:
            self._data = None
            return
        self._allocate()
        filled = min(total, self.rows)
        for key in _FIELDS:
            value = np.asarray(state[key])
            if value.shape[0] != filled:
                raise ValueError(
                    f"Replay state {key!r} has {value.shape[0]} rows, "
                    f"total_rows={total} needs {filled}"
                )
            self._data[key][:filled] = value
        if self.goal_space is not None:
            look = self._data["lookahead"]
            for row in range(0, filled, 10_000):  # bounded temporaries on a 1e6 replay
                chunk = slice(row, row + 10_000)
                look[chunk] = self._lookahead(
                    self._data["done"][chunk], self._data["next_observation"][chunk]
                )
