"""A `composer.Environment` that runs a control step's physics in one MuJoCo call when it may.

Composer runs one Python substep (task and entity hooks, the physics wrapper's step and its
divergence check, the observation schedule) per physics step: ~25 us each against ~7 us of
MuJoCo for the arm. When nothing can see the intermediate substeps, running them as one
`physics.step(nstep)` gives the same state at every point anything looks (bit for bit: it is
the MuJoCo call sequence of n separate steps), so this environment does that and changes no
timestep: `physics_timestep`, `control_timestep`, `set_timesteps` and observable delays keep
composer's meaning.

Nothing sees the intermediate substeps when
  - the task's and every entity's `before_substep`/`after_substep` are no-ops (composer's own
    test) and no extra substep hook was added, and
  - every enabled observable has composer's default update_interval 1, delay 0 and buffer_size
    1, which composer's updater observes at the last substep only.
Otherwise each step falls back to composer's substep loop. The test runs at every reset, so
enabling a delayed observable between episodes switches batching off from the next episode.
"""

from dm_control import composer
from dm_control.composer import environment as composer_environment

_SUBSTEP_HOOKS = ("before_substep", "after_substep")


def _observed_at_last_substep_only(obs):
    return (
        obs.update_interval in (None, 1) and obs.delay in (None, 0) and obs.buffer_size in (None, 1)
    )


class Environment(composer.Environment):
    """`composer.Environment` with substep batching (`batch_substeps`, default on)."""

    def __init__(self, task, *args, batch_substeps=True, **kwargs):
        self._batch_substeps = bool(batch_substeps)
        self._batching = False  # decided at every reset
        self._extra_substep_hooks = False
        self._substeps_left = 0
        super().__init__(task, *args, **kwargs)

    @property
    def batching_substeps(self):
        """True when the current episode runs each control step's physics in one call."""
        return self._batching

    def add_extra_hook(self, hook_name, hook_callable):
        if hook_name in _SUBSTEP_HOOKS:
            self._extra_substep_hooks = True
        super().add_extra_hook(hook_name, hook_callable)

    def _substeps_are_invisible(self):
        if not self._batch_substeps or self._extra_substep_hooks:
            return False
        task = self._task
        hooks = [getattr(task, name) for name in _SUBSTEP_HOOKS]
        for entity in task.root_entity.iter_entities():
            hooks += [getattr(entity, name) for name in _SUBSTEP_HOOKS]
        if not all(composer_environment._callable_is_trivial(h) for h in hooks):
            return False
        return all(
            _observed_at_last_substep_only(obs) for obs in task.observables.values() if obs.enabled
        )

    def reset(self):
        time_step = super().reset()
        self._batching = self._substeps_are_invisible()
        return time_step

    def step(self, action):
        self._substeps_left = 0
        return super().step(action)

    def _substep(self, action):
        if not self._batching:
            return super()._substep(action)
        # Composer calls this once per physics step; the first call of a control step runs them
        # all (hooks are no-ops, so skipping their calls changes nothing).
        if self._substeps_left == 0:
            self._substeps_left = self._n_sub_steps
            self._physics.step(nstep=self._n_sub_steps)
        self._substeps_left -= 1
