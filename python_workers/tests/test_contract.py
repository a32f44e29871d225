"""The task sizes lierl's estimates count (job_schema.json ``contract.tasks``, from src/job.rs ``Task``)
against the worker's envs: the network input (observation ‖ desired goal) and the action, for every
state and action representation, and which tasks have a scripted expert."""

from __future__ import annotations

import importlib

import lierl_orientation as lo
import pytest

from lierl_worker.contract import TASKS
from lierl_worker.envs.direct import DirectOrientationEnv


def spaces(task: str, state_repr: str, action_repr: str):
    if task == "direct":
        env = DirectOrientationEnv(state_repr=state_repr, action_repr=action_repr)
        return env.observation_space, env.action_space
    module = importlib.import_module(f"lierl_worker.envs.{'arm' if task == 'arm' else 'pickplace'}")
    return module.observation_space(state_repr), module.action_space(action_repr)


def test_every_task_of_the_contract_is_one_the_worker_has():
    assert sorted(TASKS) == ["arm", "direct", "pickplace"]


@pytest.mark.parametrize("task", ["direct", "arm", "pickplace"])
@pytest.mark.parametrize("state_repr", lo.REPRESENTATIONS)
def test_the_network_input_is_what_lierl_counts(task, state_repr):
    observation, _ = spaces(task, state_repr, "tangent")
    inputs = observation["observation"].shape[0] + observation["desired_goal"].shape[0]
    parts = TASKS[task]["network_inputs"]
    assert inputs == parts["orientations"] * lo.size(state_repr) + parts["other"], (task, state_repr, inputs)


@pytest.mark.parametrize("task", ["direct", "arm", "pickplace"])
@pytest.mark.parametrize("action_repr", lo.ACTION_REPRESENTATIONS)
def test_the_action_is_what_lierl_counts(task, action_repr):
    _, action = spaces(task, "tangent", action_repr)
    rotation = 3 if action_repr == "rm" else lo.size(action_repr)
    assert action.shape[0] == rotation + TASKS[task]["extra_actions"], (task, action_repr, action.shape)


def test_the_tasks_with_an_expert_are_those_with_an_expert_class():
    for task, facts in TASKS.items():
        module = importlib.import_module(f"lierl_worker.envs.{task}")
        experts = [name for name in dir(module) if name.endswith("Expert") and isinstance(getattr(module, name), type)]
        # A class imported from another module does not count: only the task's own.
        own = [name for name in experts if getattr(module, name).__module__ == module.__name__]
        assert bool(own) == facts["has_expert"], (task, own)
