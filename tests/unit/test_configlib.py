"""``sitl.configlib``: a nested TOML table overrides only the keys it names."""

from __future__ import annotations

import pytest

from seasar.autonomy.train.scs_train import SCSTrainConfig
from seasar.sitl.configlib import ConfigError, from_dict


def test_nested_table_keeps_the_enclosing_default():
    default = SCSTrainConfig()
    assert (default.env.n_uavs, default.env.n_uavs_max, default.learner.actor_lr) == (4, 8, 1e-4)
    cfg = from_dict(SCSTrainConfig, {"env": {"n_envs": 8}, "learner": {"hidden": [32, 32]}})
    assert cfg.env.n_envs == 8 and (cfg.env.n_uavs, cfg.env.n_uavs_max) == (4, 8)  # the trainer's fleet mix
    assert cfg.learner.hidden == (32, 32) and cfg.learner.actor_lr == 1e-4  # the trainer's actor rate


def test_nested_unknown_key_names_its_table():
    with pytest.raises(ConfigError, match=r"^env\.n_uav: unknown key"):
        from_dict(SCSTrainConfig, {"env": {"n_uav": 3}})
    with pytest.raises(ConfigError, match=r"^learner\.gamma: expected float"):
        from_dict(SCSTrainConfig, {"learner": {"gamma": "high"}})


@pytest.mark.parametrize(
    ("value", "why"), [(float("inf"), "finite"), (float("nan"), "finite"), (10**400, "range")]
)
def test_a_float_field_takes_only_finite_numbers(value: float, why: str):
    with pytest.raises(ConfigError, match=rf"^learner\.gamma: .*{why}"):
        from_dict(SCSTrainConfig, {"learner": {"gamma": value}})
    assert from_dict(SCSTrainConfig, {"learner": {"gamma": 1}}).learner.gamma == 1.0  # an int is a float here
