"""The critic's step as a pure function of tensors (what the critic computes on a non-empty memory), and the
one rule on compiling it, which the critic and the training config both apply."""

import pytest
import torch
from torch import nn

import torchrl_attention.critic as critic_module
import torchrl_attention.critic_step as step_module
from pipeline import memory_and_queries, seeded_critic
from torchrl_attention.critic_step import check_compilable, critic_step
from torchrl_attention.temperature import CalibratedTemperature, FixedTemperature, LearnedTemperature


@pytest.mark.parametrize("residual", [False, True])
def test_critic_step_is_the_critics_value_over_its_memory(residual):
    _, _, memory, queries = memory_and_queries()
    base = nn.Linear(4, 1) if residual else None
    critic = seeded_critic(memory, beta=3.0, base=base)
    stored = memory.read()
    want = critic(queries.clone())["state_value"].reshape(-1)
    got = critic_step(critic.encoder, queries["observation"], stored["observation"],
                      stored["value_target"].reshape(-1), 3.0, base=base)
    assert torch.equal(got, want)


def test_critic_step_and_check_compilable_are_the_critics_own():
    assert critic_module.critic_step is step_module.critic_step
    assert critic_module.check_compilable is step_module.check_compilable
    assert {"critic_step", "check_compilable"} <= set(critic_module.__all__)


def test_check_compilable_refuses_compile_with_a_calibrated_temperature_only():
    for temperature in (FixedTemperature(10.0), LearnedTemperature(10.0)):
        check_compilable(temperature, True)
    check_compilable(CalibratedTemperature(8.0), False)
    with pytest.raises(ValueError) as info:
        check_compilable(CalibratedTemperature(8.0), True)
    assert str(info.value) == ("compile and a calibrated temperature (effective_keys) exclude each other: the "
                               "calibration is no part of the compiled step")


def test_check_compilable_names_the_two_in_the_callers_words():
    with pytest.raises(ValueError) as info:
        check_compilable(CalibratedTemperature(8.0), True, compile_name="compile=true",
                         temperature_name="critic_temperature=calibrated")
    assert str(info.value) == ("compile=true and critic_temperature=calibrated exclude each other: the calibration "
                               "is no part of the compiled step")


def test_critic_compile_with_a_calibrated_temperature_names_what_was_given():
    memory, given = memory_and_queries()[2], {"temperature": CalibratedTemperature(4.0)}
    with pytest.raises(ValueError, match=r"^compile and a calibrated temperature \(effective_keys\) exclude each"):
        seeded_critic(memory, compile=True, **given)
    with pytest.raises(ValueError, match="^compile and target_keys exclude each other: the calibration is no part"):
        seeded_critic(memory, compile=True, target_keys=4.0)  # the older argument, by its name
