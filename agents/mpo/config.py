"""MPO hyper-parameters: Tonic's MPO defaults with the paper's replay overrides.

Every value the learner and the replay read lives here, with the update schedule the training
loop follows (the rest of a run's settings: agents.config.TrainConfig). Raw duals are stored
before the softplus map: dual = softplus(raw) + 1e-8.
"""

import dataclasses
import math
import numbers
from typing import Tuple

# An episode lasts at most a few hundred control steps; longer returns only cost memory.
MAX_N_STEP = 10_000


def _is_int(value):
    """An integer, or a float holding one (1e6 read from a config file); never a bool."""
    if isinstance(value, bool):
        return False
    if isinstance(value, numbers.Integral):
        return True
    return isinstance(value, float) and math.isfinite(value) and value.is_integer()


def _is_number(value):
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _is_sequence(value):
    try:
        iter(value)
    except TypeError:
        return False
    return True


@dataclasses.dataclass(frozen=True)
class MPOConfig:
    """Frozen (hashable) so it can close over jitted functions as a static value."""

    # Networks (actor and critic torsos share the sizes, as in Tonic's default model).
    hidden_sizes: Tuple[int, ...] = (256, 256)
    std_min: float = 1e-4  # policy std clamp, in agent action units ([-1, 1] box)
    std_max: float = 1.0
    obs_std_floor: float = 0.01  # running-std floor of the observation normaliser

    # Optimisers (Adam, no gradient clipping).
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    dual_lr: float = 1e-2

    # MPO (Abdolmaleki et al. 2018) E-step and decoupled M-step.
    num_samples: int = 20  # actions per state, for the E-step and the expected-SARSA target
    epsilon: float = 0.1  # E-step KL bound
    epsilon_penalty: float = 1e-3  # action-penalisation KL bound
    epsilon_mean: float = 1e-3  # M-step KL bound on the mean (per dimension)
    epsilon_std: float = 1e-6  # M-step KL bound on the std (per dimension)
    init_log_temperature: float = 1.0
    init_log_alpha_mean: float = 1.0
    init_log_alpha_std: float = 10.0
    init_log_penalty_temperature: float = 1.0
    min_log_dual: float = -18.0  # raw duals clamped below at this after every step
    per_dim_constraining: bool = True
    action_penalization: bool = True

    # Targets and returns.
    target_tau: float = 0.005  # Polyak coefficient, applied after every gradient step
    discount: float = 0.99
    n_step: int = 1  # n-step return length (DEP-RL's configs use 1; Tonic's MPO fallback 5)

    # Replay schedule (paper overrides; "steps" count all parallel environments together).
    replay_size: int = 1_000_000
    batch_size: int = 256
    batch_iterations: int = 30
    steps_before_batches: int = 1_000_000
    steps_between_batches: int = 50
    # Hindsight relabelling (agents.hindsight; not in the paper, 0 = off): the share of each
    # batch whose goal is replaced by one the episode later achieved.
    hindsight_fraction: float = 0.0

    def __post_init__(self):
        # Every field is checked here, with its valid range in the message, so a bad value
        # fails when the run is configured, not later as NaN losses or a PhysicsError.
        if isinstance(self.hidden_sizes, (str, bytes)) or not _is_sequence(self.hidden_sizes):
            raise ValueError(
                f"MPOConfig.hidden_sizes must be positive integers, got {self.hidden_sizes!r}"
            )
        if not self.hidden_sizes or not all(_is_int(h) and h > 0 for h in self.hidden_sizes):
            raise ValueError(
                f"MPOConfig.hidden_sizes must be non-empty positive ints, got {self.hidden_sizes}"
            )
        # Tuples keep the dataclass hashable; accept a list for convenience.
        object.__setattr__(self, "hidden_sizes", tuple(int(h) for h in self.hidden_sizes))
        for name, low in (
            ("num_samples", 1),
            ("n_step", 1),
            ("replay_size", 1),
            ("batch_size", 1),
            ("batch_iterations", 1),
            ("steps_between_batches", 1),
            ("steps_before_batches", 0),
        ):
            value = getattr(self, name)
            high = MAX_N_STEP if name == "n_step" else None
            if not (_is_int(value) and value >= low and (high is None or value <= high)):
                kind = "a positive integer" if low == 1 else f"an integer >= {low}"
                limit = f" <= {high}" if high is not None else ""
                raise ValueError(f"MPOConfig.{name} must be {kind}{limit}, got {value!r}")
            object.__setattr__(self, name, int(value))  # 1e6 from a config file -> 1000000
        for name in (
            "actor_lr",
            "critic_lr",
            "dual_lr",
            "epsilon",
            "epsilon_penalty",
            "epsilon_mean",
            "epsilon_std",
            "std_min",
            "std_max",
            "obs_std_floor",
        ):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"MPOConfig.{name} must be a finite number > 0, got {value!r}")
        for name in (
            "init_log_temperature",
            "init_log_alpha_mean",
            "init_log_alpha_std",
            "init_log_penalty_temperature",
            "min_log_dual",
        ):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value)):
                raise ValueError(f"MPOConfig.{name} must be a finite number, got {value!r}")
        for name in ("per_dim_constraining", "action_penalization"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(
                    f"MPOConfig.{name} must be true or false, got {getattr(self, name)!r}"
                )
        if not (_is_number(self.hindsight_fraction) and 0.0 <= self.hindsight_fraction <= 1.0):
            raise ValueError(
                "MPOConfig.hindsight_fraction must be a number in [0, 1] (0 = off), got "
                f"{self.hindsight_fraction!r}"
            )
        if self.std_min > self.std_max:
            raise ValueError(
                f"MPOConfig.std_min ({self.std_min}) must be <= std_max ({self.std_max})"
            )
        if not (_is_number(self.target_tau) and 0 < self.target_tau <= 1):
            raise ValueError(f"MPOConfig.target_tau must be in (0, 1], got {self.target_tau!r}")
        if not (_is_number(self.discount) and 0 <= self.discount <= 1):
            raise ValueError(f"MPOConfig.discount must be in [0, 1], got {self.discount!r}")
        if self.batch_size > self.replay_size:
            raise ValueError(
                f"MPOConfig.batch_size ({self.batch_size}) exceeds replay_size ({self.replay_size})"
            )

    def replace(self, **kw) -> "MPOConfig":
        """A copy with some fields changed; unknown names raise ValueError listing valid ones."""
        valid = [f.name for f in dataclasses.fields(self)]
        unknown = sorted(set(kw) - set(valid))
        if unknown:
            raise ValueError(f"unknown MPOConfig field(s) {unknown}; valid fields: {valid}")
        return dataclasses.replace(self, **kw)
