"""TrainConfig: everything one training run reads, as data (flags only fill it in)."""

import dataclasses
import typing

from agents.dep import DEPConfig
from agents.mpo.config import MPOConfig


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One agent's training run. Step counts are environment steps summed over all W envs
    (Tonic's convention), so the update ratio is batch_iterations / steps_between_batches."""

    mpo: MPOConfig = MPOConfig()
    dep: DEPConfig = DEPConfig()
    use_dep: bool = True  # DEP alone before the first batch, then interventions (DEP-RL)
    num_envs: int = 10  # W environments stepped in lockstep in one process
    total_steps: int = 5_000_000
    eval_every: int = 100_000  # steps between greedy evaluations (one CSV row each)
    eval_episodes: int = 20  # greedy episodes on random training targets per evaluation
    checkpoint_every: int = 100_000  # steps between checkpoints (the most a kill can lose)
    keep_checkpoints: int = 2
    time_limit: float = 3.0  # s per episode
    # Training-target distribution of the environment ('box' or 'joint', see arm_suite.reach).
    target_distribution: str = "box"
    # Convergence (recorded by every run): greedy success >= converge_success on random training
    # targets and on the fixed evaluation target, at converge_consecutive evaluations in a row.
    converge_success: float = 0.95
    converge_consecutive: int = 2
    # If > 0, stop this many steps after convergence instead of at total_steps (off: the
    # paper's fixed budget stays the default).
    stop_after_converged: int = 0

    def __post_init__(self):
        for name in (
            "num_envs",
            "total_steps",
            "eval_every",
            "eval_episodes",
            "checkpoint_every",
            "keep_checkpoints",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value <= 0:
                raise ValueError(f"TrainConfig.{name} must be a positive integer, got {value!r}")
        if not 0 < self.converge_success <= 1:
            raise ValueError(
                f"TrainConfig.converge_success must be in (0, 1], got {self.converge_success!r}"
            )
        if (
            int(self.converge_consecutive) != self.converge_consecutive
            or self.converge_consecutive < 1
        ):
            raise ValueError(
                f"TrainConfig.converge_consecutive must be an integer >= 1, got "
                f"{self.converge_consecutive!r}"
            )
        if (
            int(self.stop_after_converged) != self.stop_after_converged
            or self.stop_after_converged < 0
        ):
            raise ValueError(
                f"TrainConfig.stop_after_converged must be an integer >= 0 (steps; 0 = "
                f"off), got {self.stop_after_converged!r}"
            )
        if not self.time_limit > 0:
            raise ValueError(f"TrainConfig.time_limit must be > 0 s, got {self.time_limit!r}")

    def to_dict(self):
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data):
        data = dict(data)
        unknown = set(data) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown TrainConfig field(s) {sorted(unknown)}")
        mpo = MPOConfig(**data.pop("mpo", {}))
        dep = DEPConfig(**data.pop("dep", {}))
        return cls(mpo=mpo, dep=dep, **data)


def _coerce(text, current, name):
    """Parses a flag string into the type of the field's current value."""
    try:
        if isinstance(current, bool):
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return text.lower() in ("true", "1")
        if isinstance(current, int):
            return int(float(text)) if float(text).is_integer() else int(text)
        if isinstance(current, float):
            return float(text)
        if isinstance(current, tuple):
            return tuple(int(v) for v in text.strip("()[] ").split(",") if v.strip())
        return type(current)(text)
    except ValueError:
        raise ValueError(
            f"cannot parse {text!r} for {name} (a {type(current).__name__}, currently {current!r})"
        ) from None


def apply_overrides(config, overrides):
    """Returns `config` with 'field=value' strings applied; nested as 'mpo.batch_size=128'.

    Raises ValueError naming the bad field and listing the valid ones.
    """
    changes = {"": {}, "mpo": {}, "dep": {}}
    for item in overrides:
        if "=" not in item:
            raise ValueError(
                f"override {item!r} must look like field=value (e.g. mpo.batch_size=128)"
            )
        key, text = (s.strip() for s in item.split("=", 1))
        part, _, field = key.rpartition(".")
        if part not in changes:
            raise ValueError(f"override {key!r}: prefix must be mpo. or dep. or none")
        target = config if not part else getattr(config, part)
        valid = [
            f.name
            for f in dataclasses.fields(target)
            if not (not part and f.name in ("mpo", "dep"))
        ]
        if field not in valid:
            raise ValueError(
                f"unknown field {key!r}; valid {part or 'TrainConfig'} fields: {valid}"
            )
        changes[part][field] = _coerce(text, getattr(target, field), key)
    return dataclasses.replace(
        config,
        mpo=dataclasses.replace(config.mpo, **changes["mpo"]),
        dep=dataclasses.replace(config.dep, **changes["dep"]),
        **changes[""],
    )


def describe_fields(config: TrainConfig) -> typing.List[str]:
    """Every overridable key with its current value, for --help texts."""
    out = [
        f"{f.name}={getattr(config, f.name)!r}"
        for f in dataclasses.fields(config)
        if f.name not in ("mpo", "dep")
    ]
    for part in ("mpo", "dep"):
        sub = getattr(config, part)
        out += [f"{part}.{f.name}={getattr(sub, f.name)!r}" for f in dataclasses.fields(sub)]
    return out
