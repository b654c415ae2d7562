"""emosim.limits, emosim.jsonout, emosim.cli.argtypes and emosim.npzfile: the pieces the hostile suite relies on."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from emosim.cli.argtypes import float_in, int_in, limited_float, seed
from emosim.errors import ConfigError, DataError, LimitError
from emosim.jsonout import NON_FINITE_KEY, json_safe, to_json
from emosim.limits import Limits, check_fps, check_limit, current_limits, env_name
from emosim.npzfile import read_npz


def test_limits_default_and_raised_by_environment(monkeypatch):
    assert current_limits() == Limits()
    monkeypatch.setenv("EMOSIM_MAX_FRAMES", "2e6")
    assert current_limits().max_frames == 2_000_000 and isinstance(current_limits().max_frames, int)
    check_limit("max_frames", 1_500_000, "x")  # within the raised limit
    monkeypatch.setenv("EMOSIM_MAX_FRAMES", "-1")
    with pytest.raises(ConfigError, match="EMOSIM_MAX_FRAMES='-1': expected a positive number"):
        current_limits()


def test_limit_error_names_value_limit_and_variable():
    with pytest.raises(LimitError) as info:
        check_limit("max_fps", 1e9, "walk.bvh: fps")
    message = str(info.value)
    assert message.startswith("walk.bvh: fps: 1e+09 exceeds the limit of 1000")
    assert env_name("max_fps") in message
    with pytest.raises(LimitError):
        check_limit("max_seconds", math.nan, "nan seconds")  # NaN is not within any limit
    with pytest.raises(LimitError, match="clip: fps: 0.001 is below the minimum of 1 .*EMOSIM_MIN_FPS"):
        check_fps(1e-3, "clip: fps")
    check_fps(30.0, "clip: fps")


def test_json_safe_nulls_non_finite_and_says_why():
    out = json_safe({"loss": math.nan, "ok": 1.5, "table": [[1.0, math.inf]], "inner": {"low": -math.inf},
                     "arr": np.array([1, 2]), "scalar": np.float32(0.5)})
    assert out["loss"] is None and out["ok"] == 1.5 and out["table"] == [[1.0, None]]
    assert out[NON_FINITE_KEY] == {"loss": "nan", "table[0][1]": "inf"}
    assert out["inner"] == {"low": None, NON_FINITE_KEY: {"low": "-inf"}}
    assert out["arr"] == [1, 2] and out["scalar"] == 0.5
    text = to_json([math.nan, {"a": math.inf}])
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == [None, {"a": None, NON_FINITE_KEY: {"a": "inf"}}]


@pytest.mark.parametrize("text, ok", [("3", True), ("0", False), ("11", False), ("3.0", False), ("x", False),
                                      ("9" * 100, False)])
def test_int_in(text, ok):
    parse = int_in(1, 10)
    if ok:
        assert parse(text) == int(text)
    else:
        with pytest.raises(argparse.ArgumentTypeError, match=r"not an integer in \[1, 10\]"):
            parse(text)


@pytest.mark.parametrize("text", ["nan", "inf", "-1", "0", "1e999", "abc", ""])
def test_float_in_refuses(text):
    with pytest.raises(argparse.ArgumentTypeError):
        float_in(0.0, 100.0)(text)


def test_limited_float_and_seed(monkeypatch):
    assert limited_float("max_fps")("120") == 120.0
    with pytest.raises(argparse.ArgumentTypeError, match="EMOSIM_MAX_FPS"):
        limited_float("max_fps")("5000")
    monkeypatch.setenv("EMOSIM_MAX_FPS", "10000")
    assert limited_float("max_fps")("5000") == 5000.0
    assert seed("4294967295") == 2**32 - 1
    with pytest.raises(argparse.ArgumentTypeError):
        seed("-1")


def test_read_npz_kinds_version_and_keys(tmp_path):
    path = tmp_path / "a.npz"
    np.savez(path, format_version=np.int64(1), x=np.arange(3.0), flags=np.array([0, 1]), name=np.str_("n"))
    got = read_npz(path, "thing", {"x": "finite", "flags": "bool", "name": "str"}, required=("x",), version=1)
    assert got["flags"].dtype == bool and str(got["name"]) == "n" and int(got["format_version"]) == 1
    with pytest.raises(DataError, match="a.npz: not an emosim thing, missing y"):
        read_npz(path, "thing", {"x": "finite"}, required=("x", "y"))
    with pytest.raises(DataError, match="reads versions 1 to 0"):
        read_npz(path, "thing", {}, version=0)
    with pytest.raises(DataError, match="field 'name' has dtype <U1; expected real numbers"):
        read_npz(path, "thing", {"name": "float"})
    np.savez(path, x=np.array([1.0, np.nan]))
    assert np.isnan(read_npz(path, "thing", {"x": "float"})["x"][1])  # "float" allows NaN
    with pytest.raises(DataError, match="1 non-finite value"):
        read_npz(path, "thing", {"x": "finite"})
