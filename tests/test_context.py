"""Distributions over emotions from text, mappings and context tables (the E of Eq. 1 and 2)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from emosim.constants import EMOTIONS
from emosim.errors import ConfigError, DataError
from emosim.model.context import (ContextTable, as_distribution, context_distribution, default_context_table,
                                  format_distribution, load_context_table, parse_distribution)


def test_listed_emotions_keep_their_value_and_the_rest_share_what_is_left():
    p = parse_distribution("joy:0.4,sadness:0.1", EMOTIONS)
    assert p.tolist() == pytest.approx([0.4, 0.1, 0.5 / 3, 0.5 / 3, 0.5 / 3])
    assert parse_distribution("fear", EMOTIONS).tolist() == [0.0, 0.0, 1.0, 0.0, 0.0]
    assert parse_distribution("joy:0.7,sadness:0.3", EMOTIONS).tolist() == pytest.approx([0.7, 0.3, 0, 0, 0])
    assert np.allclose(as_distribution(None, EMOTIONS), 0.2)


@pytest.mark.parametrize("text, match", [("happy:0.5", "unknown emotion 'happy'"), ("joy:0.4,joy:0.2", "twice"),
                                         ("joy:abc", "expected emotion:probability"), ("joy:0.8,fear:0.5", "sum to 1.3"),
                                         ("joy:-0.1", "probability in"), ("joy,fear", "expected emotion:probability"),
                                         ("", "expected e.g.")])
def test_bad_distributions_name_the_value(text, match):
    with pytest.raises(ConfigError, match=match):
        parse_distribution(text, EMOTIONS)


def test_arrays_must_be_complete_distributions():
    with pytest.raises(ConfigError, match="summing to 1"):
        as_distribution(np.array([0.5, 0.2, 0.1, 0.1, 0.0]), EMOTIONS)
    with pytest.raises(ConfigError, match="expected 5 probabilities"):
        as_distribution(np.ones(3) / 3, EMOTIONS)


def test_the_shipped_table_makes_praise_mostly_pride_and_joy():
    table = default_context_table()
    p = context_distribution("praised", table, EMOTIONS)
    assert p[EMOTIONS.index("pride")] + p[EMOTIONS.index("joy")] >= 0.8
    assert int(np.argmax(context_distribution("threatened", table, EMOTIONS))) == EMOTIONS.index("fear")
    for label in table.contexts:  # every row is a distribution over the five emotions
        assert sum(table(label).values()) == pytest.approx(1.0)
    with pytest.raises(ConfigError, match="unknown context 'bored'.*praised"):
        table("bored")


def test_a_model_with_fewer_emotions_gets_the_table_conditioned_on_them():
    table = ContextTable("t", EMOTIONS, {"a": {"joy": 1.0}, "b": {"joy": 0.3, "sadness": 0.1, "anger": 0.6}})
    assert context_distribution("a", table, ["joy", "sadness"]).tolist() == [1.0, 0.0]
    assert context_distribution("b", table, ["joy", "sadness"]).tolist() == pytest.approx([0.75, 0.25])
    with pytest.raises(ConfigError, match="no probability on fear"):
        context_distribution("a", table, ["fear"])
    with pytest.raises(ConfigError, match="unknown emotion 'happy'"):
        context_distribution("x", lambda _: {"happy": 1.0}, ["joy"])
    # any callable serves as a context source; what it leaves out shares the rest
    assert context_distribution("x", lambda _: {"sadness": 0.6}, ["joy", "sadness"]).tolist() == pytest.approx([0.4, 0.6])


def test_table_files_are_validated_with_their_path(tmp_path):
    good = tmp_path / "t.json"
    good.write_text(json.dumps({"name": "mine", "contexts": {"hugged": {"joy": 0.9}}}))
    t = load_context_table(good)
    assert t.name == "mine" and t("hugged")["joy"] == pytest.approx(0.9) and t("hugged")["fear"] == pytest.approx(0.025)
    assert load_context_table(good).to_dict()["contexts"]["hugged"] == t("hugged")
    for text, match in [("{", "not a JSON context table"), ('{"contexts": []}', "expected"),
                        ('{"contexts": {"x": {"joy": 2}}}', "probability in"),
                        ('{"contexts": {"x": 3}}', "not a mapping")]:
        bad = tmp_path / "bad.json"
        bad.write_text(text)
        with pytest.raises(DataError, match=match) as err:
            load_context_table(bad)
        assert str(bad) in str(err.value)
    with pytest.raises(DataError, match="no such context table"):
        load_context_table(tmp_path / "missing.json")


def test_format_distribution_lists_the_most_probable_first():
    assert format_distribution(np.array([0.1, 0.7, 0.2]), ["a", "b", "c"], top=2) == "b 0.70, c 0.20"
