"""The controller's learning parameters: defaults and what is refused."""

from __future__ import annotations

import pytest

from birdie.control.controller_config import ControllerConfig, ControllerConfigError


def test_learning_parameters_default_and_are_checked() -> None:
    """eval_every defaults to 5, learn_batch to 0 (no learner), policy_wait_s to 120 s;
    negative or non-integer counts, a batch outside learning mode and a wait that is not a
    positive finite number of seconds are refused naming the parameter."""
    config = ControllerConfig.from_params({"mode": "learning", "learn_batch": 10})
    assert (config.eval_every, config.learn_batch, config.policy_wait_s) == (5, 10, 120.0)
    for params, message in (
        ({"eval_every": -1}, "`eval_every` must be an integer >= 0"),
        ({"mode": "learning", "learn_batch": 2.5}, "`learn_batch` must be an integer >= 0"),
        ({"learn_batch": 10}, "`learn_batch` = 10 needs `mode` = 'learning'"),
        ({"policy_wait_s": 0}, "`policy_wait_s` must be finite and > 0"),
        ({"policy_wait_s": float("inf")}, "`policy_wait_s` must be finite and > 0"),
    ):
        with pytest.raises(ControllerConfigError, match=message):
            ControllerConfig.from_params(params)
