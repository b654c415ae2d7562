"""emosim.config_check: choices read from Literal types, range checks, and the configs that use them."""

from __future__ import annotations

import dataclasses
from typing import Literal

import pytest

from emosim.config_check import check_choices, check_range, choices, literal_choices, literal_fields
from emosim.errors import ConfigError
from emosim.mirror import MirrorConfig
from emosim.model.config import ModelConfig, RecognitionConfig, TrainConfig, fast, paper
from emosim.sim.config import MODES, TrackConfig
from retarget.config import CALIBRATION_MODES, RetargetConfig

Mode = Literal["pd", "assist", "balance"]


@dataclasses.dataclass(frozen=True)
class _Toy:
    mode: Mode = "pd"
    look: Literal["up", "down"] | None = None
    name: str = "free text"

    def __post_init__(self):
        check_choices(self)


def test_the_allowed_values_come_from_the_literal():
    assert choices(_Toy, "mode") == ("pd", "assist", "balance")
    assert literal_choices(Literal["a"] | None) == (("a",), True)
    assert literal_choices(str) is None
    with pytest.raises(ConfigError, match="_Toy.name is no Literal-typed field"):
        choices(_Toy, "name")


def test_a_value_outside_the_literal_is_refused_with_the_choices():
    _Toy(mode="balance", look="up", name="anything")
    with pytest.raises(ConfigError, match="^unknown mode 'x'; expected one of pd, assist, balance$"):
        _Toy(mode="x")
    with pytest.raises(ConfigError, match="^unknown look 'left'; expected one of up, down, or None$"):
        _Toy(look="left")
    with pytest.raises(ConfigError, match="unknown mode 1"):
        _Toy(mode=1)


@pytest.mark.parametrize("kwargs, message", [
    (dict(value=-1, ge=0), "n must be >= 0, got -1"),
    (dict(value=0, gt=0, le=1), "n must be > 0 and <= 1, got 0"),
    (dict(value=1.5, ge=0, integer=True), "n must be an integer >= 0, got 1.5"),
    (dict(value=float("nan"), ge=0), "n must be a number >= 0, got nan"),
    (dict(value="3", ge=0), "n must be a number >= 0, got '3'"),
    (dict(value=True, ge=0), "n must be a number >= 0, got True"),
])
def test_check_range_refuses(kwargs, message):
    with pytest.raises(ConfigError, match=f"^{message}$"):
        check_range("n", **kwargs)


def test_check_range_accepts_the_bounds_themselves():
    check_range("n", 0, ge=0, le=0)
    check_range("n", 2.0, ge=2, integer=True)


_CONFIGS = [ModelConfig, TrainConfig, RecognitionConfig, TrackConfig, RetargetConfig, MirrorConfig]


@pytest.mark.parametrize("cls", _CONFIGS, ids=lambda c: c.__name__)
def test_every_literal_field_of_every_config_refuses_an_unknown_value(cls):
    default = cls()
    fields = literal_fields(cls)
    assert fields, f"{cls.__name__} has no Literal-typed field"
    for name, values, optional in fields:
        assert getattr(default, name) in values or (optional and getattr(default, name) is None), \
            f"{cls.__name__}.{name}'s default is not one of its choices"
        for value in values:  # every listed value is accepted
            dataclasses.replace(default, **{name: value})
        with pytest.raises(ConfigError, match=f"'no-such-value'; expected one of {', '.join(map(str, values))}"):
            dataclasses.replace(default, **{name: "no-such-value"})


def test_the_published_tuples_are_the_literals():
    from emosim.mirror import STATE_PBS
    from emosim.model.likelihood import PB_MODES, LikelihoodModel

    assert MODES == choices(TrackConfig, "mode") == ("kinematic", "pd", "assist", "balance")
    assert PB_MODES == choices(LikelihoodModel, "pb_mode") and STATE_PBS == choices(MirrorConfig, "state_pb")
    assert CALIBRATION_MODES == choices(RetargetConfig, "calibrate")
    with pytest.raises(ConfigError, match="unknown tracking mode 'walk'; expected one of kinematic, pd, assist, balance"):
        TrackConfig(mode="walk")


@pytest.mark.parametrize("preset", [paper, fast], ids=["paper", "fast"])
def test_the_presets_pass_their_own_checks_and_round_trip(preset):
    from emosim.model.config import Preset

    p = preset()
    assert Preset.from_dict(p.to_dict()) == p


def test_a_preset_saved_with_the_removed_options_loads_when_they_are_off():
    from emosim.model.config import Preset

    d = fast().to_dict()
    old = {**d, "train": {**d["train"], "grad_clip": 0.0, "weight_decay": 0.0}}
    assert Preset.from_dict(old) == fast()
    with pytest.raises(ConfigError, match="sets weight_decay=0.1, an option emosim no longer has"):
        Preset.from_dict({**d, "train": {**d["train"], "weight_decay": 0.1}})
