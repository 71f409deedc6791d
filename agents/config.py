"""TrainConfig: everything one training run reads, as data (flags only fill it in)."""

import dataclasses
import math
import typing

from agents.dep import DEPConfig
from agents.mpo.acting import GREEDY_ACTIONS
from agents.mpo.config import MPOConfig, _is_int, _is_number

# Environment seeds are seed * 10007 + index (agents.loop.env_seed): more envs would collide
# with the evaluation environments' seeds.
MAX_NUM_ENVS = 1000
MAX_STEPS = 10**12  # env steps; years of training at any speed this code reaches
MAX_TIME_LIMIT = 3600.0  # s per episode; the paper's is 3 s
TARGET_DISTRIBUTIONS = ("box", "joint")  # arm_suite.reach's training-target distributions
MAX_TARGET_JOINT_MARGIN_DEG = 60.0  # half of arm_suite's 0-120 degree joint ranges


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
    # s per episode; None: the environment's own (the arm's tasks: 3 s; a dm_control suite
    # task: its own limit), resolved when the run is created so config.json holds the number.
    time_limit: typing.Optional[float] = None
    # Training-target distribution of the environment ('box' or 'joint', see arm_suite.reach);
    # other environments have no targets and ignore it.
    target_distribution: str = "box"
    # Training targets keep both joint angles this far (degrees) inside the joint ranges.
    target_joint_margin_deg: float = 0.0
    # The deterministic action of evaluations (the convergence criterion's and, through
    # load_policy, analysis'): 'mean' (Tonic's test action, the Gaussian mean) or
    # 'executed_mean' (the mean of the clipped executed action; agents.mpo.acting).
    greedy_action: str = "mean"
    # Convergence (recorded by every run): greedy success >= converge_success on random training
    # targets and on the fixed evaluation target, at converge_consecutive evaluations in a row.
    converge_success: float = 0.95
    converge_consecutive: int = 2
    # If > 0, stop this many steps after convergence instead of at total_steps (off: the
    # paper's fixed budget stays the default).
    stop_after_converged: int = 0
    # If > 0, also keep the policy every this many steps as snapshots/policy_<step>.npz
    # (agents.policy.SNAPSHOT_DIR; ~100 KB each at the study preset), so an agent can
    # be evaluated at any earlier training length without retraining (how the metrics drift
    # with training length, and the stop that a fixed-budget rule would have made).
    snapshot_every: int = 0

    def __post_init__(self):
        # Every field is checked here, with its valid range in the message: a bad value fails
        # before a run writes anything (agents.workdir.resolve), not hours later.
        if not isinstance(self.mpo, MPOConfig) or not isinstance(self.dep, DEPConfig):
            raise ValueError("TrainConfig.mpo and .dep must be MPOConfig and DEPConfig")
        if not isinstance(self.use_dep, bool):
            raise ValueError(f"TrainConfig.use_dep must be true or false, got {self.use_dep!r}")
        for name, low, high in (
            ("num_envs", 1, MAX_NUM_ENVS),
            ("total_steps", 1, MAX_STEPS),
            ("eval_every", 1, MAX_STEPS),
            ("eval_episodes", 1, None),
            ("checkpoint_every", 1, MAX_STEPS),
            ("keep_checkpoints", 1, None),
            ("converge_consecutive", 1, None),
            ("stop_after_converged", 0, None),
            ("snapshot_every", 0, MAX_STEPS),
        ):
            value = getattr(self, name)
            if not (_is_int(value) and value >= low and (high is None or value <= high)):
                if name in ("stop_after_converged", "snapshot_every"):
                    what = "an integer >= 0 (steps; 0 = off)"
                elif name == "converge_consecutive":
                    what = "an integer >= 1"
                else:
                    what = "a positive integer" + (f" <= {high}" if high else "")
                raise ValueError(f"TrainConfig.{name} must be {what}, got {value!r}")
            object.__setattr__(self, name, int(value))
        if not (_is_number(self.converge_success) and 0 < self.converge_success <= 1):
            raise ValueError(
                f"TrainConfig.converge_success must be in (0, 1], got {self.converge_success!r}"
            )
        if self.time_limit is not None and not (
            _is_number(self.time_limit)
            and math.isfinite(self.time_limit)
            and 0 < self.time_limit <= MAX_TIME_LIMIT
        ):
            raise ValueError(
                f"TrainConfig.time_limit must be a number of seconds in (0, {MAX_TIME_LIMIT}] "
                f"(or unset: the environment's own), got {self.time_limit!r}"
            )
        if self.target_distribution not in TARGET_DISTRIBUTIONS:
            raise ValueError(
                f"TrainConfig.target_distribution must be one of {TARGET_DISTRIBUTIONS}, "
                f"got {self.target_distribution!r}"
            )
        if self.greedy_action not in GREEDY_ACTIONS:
            raise ValueError(
                f"TrainConfig.greedy_action must be one of {GREEDY_ACTIONS}, "
                f"got {self.greedy_action!r}"
            )
        if not (
            _is_number(self.target_joint_margin_deg)
            and math.isfinite(self.target_joint_margin_deg)
            and 0 <= self.target_joint_margin_deg < MAX_TARGET_JOINT_MARGIN_DEG
        ):
            raise ValueError(
                "TrainConfig.target_joint_margin_deg must be a number of degrees in "
                f"[0, {MAX_TARGET_JOINT_MARGIN_DEG}), got {self.target_joint_margin_deg!r}"
            )
        object.__setattr__(self, "target_joint_margin_deg", float(self.target_joint_margin_deg))
        rows = self.mpo.replay_size // self.num_envs
        if rows < self.mpo.n_step:
            raise ValueError(
                f"mpo.replay_size // num_envs = {rows} must be >= mpo.n_step = "
                f"{self.mpo.n_step} (the replay keeps replay_size / num_envs steps per env)"
            )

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
        if current is None:  # an unset optional number (time_limit)
            return float(text)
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


def flat_fields(data, prefix=""):
    """A nested settings dict (TrainConfig.to_dict()) as {'mpo.batch_size': 256, ...}; lists
    become tuples so values compare as the dataclass fields do."""
    out = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(flat_fields(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = tuple(value) if isinstance(value, list) else value
    return out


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
