"""agents.loop wiring: the replay holds the agent-space actions whose env-space commands the
environments executed (a replay of commands would train the critic on the wrong actions)."""

import dataclasses

import numpy as np
import pytest

from agents.loop import Trainer
from agents.mpo.acting import to_env_action
from agents.presets import PRESETS


def _recorded_trainer(config):
    """A trainer whose replay insertions and environment steps are recorded."""
    trainer = Trainer("baseline_pos_id2", 0, config)
    stored, executed = [], []
    add = trainer.replay.add

    def recording_add(obs, action, *args, **kwargs):
        stored.append(np.array(action))
        return add(obs, action, *args, **kwargs)

    trainer.replay.add = recording_add
    for env in trainer.envs:
        step = env.step

        def recording_step(command, step=step):
            executed.append(np.array(command))
            return step(command)

        env.step = recording_step
    return trainer, stored, executed


def _check_replay_actions(trainer, stored, executed, iterations):
    for _ in range(iterations):
        trainer.step()
    w = len(trainer.envs)
    stored = np.concatenate(stored)
    executed = np.array(executed)
    assert stored.shape == executed.shape == (iterations * w, 6)
    np.testing.assert_allclose(to_env_action(stored), executed, atol=1e-6)
    # Agent space is [-1, 1] (and beyond, unsquashed); commands are in [0, 1].
    assert stored.min() < -0.05, stored.min()


@pytest.mark.parametrize("use_dep", [True, False])
def test_replay_stores_agent_actions_during_warmup(use_dep):
    config = dataclasses.replace(PRESETS["tiny"], use_dep=use_dep)
    trainer, stored, executed = _recorded_trainer(config)
    _check_replay_actions(trainer, stored, executed, iterations=30)


def test_replay_stores_agent_actions_of_the_policy():
    config = PRESETS["tiny"]
    trainer, stored, executed = _recorded_trainer(config)
    trainer.steps = config.mpo.steps_before_batches  # policy phase, without compiling updates
    trainer.update = lambda: None
    _check_replay_actions(trainer, stored, executed, iterations=30)
