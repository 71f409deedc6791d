"""MPO hyper-parameters: Tonic's MPO defaults with the paper's replay overrides.

Every value the learner, the replay and the training loop read lives here (reference.md
section 3). Raw duals are stored before the softplus map: dual = softplus(raw) + 1e-8.
"""

import dataclasses
from typing import Tuple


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

    def __post_init__(self):
        # Tuples keep the dataclass hashable; accept a list for convenience.
        object.__setattr__(self, "hidden_sizes", tuple(int(h) for h in self.hidden_sizes))
        if not self.hidden_sizes or any(h <= 0 for h in self.hidden_sizes):
            raise ValueError(
                f"hidden_sizes must be non-empty positive ints, got {self.hidden_sizes}"
            )
        for name in (
            "num_samples",
            "n_step",
            "replay_size",
            "batch_size",
            "batch_iterations",
            "steps_between_batches",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
            object.__setattr__(self, name, int(value))  # 1e6 from a config file -> 1000000
        sbb = self.steps_before_batches
        if isinstance(sbb, bool) or int(sbb) != sbb or sbb < 0:
            raise ValueError(f"steps_before_batches must be an integer >= 0, got {sbb!r}")
        object.__setattr__(self, "steps_before_batches", int(sbb))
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
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.std_min > self.std_max:
            raise ValueError(f"std_min ({self.std_min}) must be <= std_max ({self.std_max})")
        if not 0 < self.target_tau <= 1:
            raise ValueError(f"target_tau must be in (0, 1], got {self.target_tau!r}")
        if not 0 <= self.discount <= 1:
            raise ValueError(f"discount must be in [0, 1], got {self.discount!r}")
        if self.batch_size > self.replay_size:
            raise ValueError(
                f"batch_size ({self.batch_size}) exceeds replay_size ({self.replay_size})"
            )

    def replace(self, **kw) -> "MPOConfig":
        """A copy with some fields changed; unknown names raise ValueError listing valid ones."""
        valid = [f.name for f in dataclasses.fields(self)]
        unknown = sorted(set(kw) - set(valid))
        if unknown:
            raise ValueError(f"unknown MPOConfig field(s) {unknown}; valid fields: {valid}")
        return dataclasses.replace(self, **kw)
