"""The engines' JSON deserializer (``app.db.json_codec.loads``: orjson, the standard library
for what orjson refuses) reads every text as the same values as ``json.loads``: floats bit for
bit, the literals ``json.dumps`` writes and orjson refuses, and rows read back from both
databases (issue 17: a wheel's first refresh parses its stored analyses)."""

from __future__ import annotations

import json
import math
import struct

import numpy as np
import pytest

from app.db import json_codec


def _same(a, b) -> bool:
    """Equal values of equal types, floats bit for bit (NaN equal to NaN)."""
    if type(a) is not type(b):
        return False
    if type(a) is float:
        return struct.pack("<d", a) == struct.pack("<d", b)
    if type(a) is list:
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if type(a) is dict:
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    return a == b


def test_loads_gives_the_values_of_json_loads():
    rng = np.random.default_rng(17)
    floats = np.concatenate([
        rng.normal(0, 1, 4000), rng.normal(0, 1e6, 2000), 10.0 ** rng.uniform(-300, 300, 2000),
        rng.uniform(-1, 1, 2000) * 1e-310, [0.0, -0.0, 5e-324, 1.7976931348623157e308],
    ])  # fmt: skip
    texts = [json.dumps(float(x)) for x in floats] + [
        json.dumps([float(x) for x in floats[:500]]),
        json.dumps({"a": 1, "b": [1, 2.5, None, True, "é"], "c": {"d": -3}}),
        json.dumps({"nan": math.nan, "inf": math.inf, "ninf": -math.inf}),  # stdlib literals
        json.dumps(2**80),  # beyond 64 bits
        '"\\ud800"',  # a lone surrogate
        '{"k": 1, "k": 2}',  # a repeated key: the last wins
        "1e400",
    ]
    for t in texts:
        assert _same(json_codec.loads(t), json.loads(t)), t
        assert _same(json_codec.loads(t.encode()), json.loads(t)), t
    with pytest.raises(ValueError):
        json_codec.loads("{not json")


@pytest.mark.db
def test_documents_read_back_through_the_engine_as_json_loads_reads_them(app):
    """A stored document (floats, nested lists, a 41-bit integer; on SQLite a NaN written by
    ``json.dumps``, as rows of before may hold — PostgreSQL refuses it) reads back through the
    engine as ``json.loads`` of its stored text."""
    from sqlalchemy import Text, cast, select

    from app.db.models import ShapeChoice

    rng = np.random.default_rng(3)
    doc = {"levels": [[float(x) for x in rng.normal(0, 30, 7)] for _ in range(5)],
           "n": 2**40, "s": "ü"}  # fmt: skip
    sqlite = app.state.engine.dialect.name == "sqlite"
    if sqlite:
        doc["old"] = math.nan
    with app.state.sessionmaker() as session:
        row = ShapeChoice(shapes="recent", chosen=True, meets_targets=True, reason="t",
                          n_histories=1, n_scored=1, evidence=doc)  # fmt: skip
        session.add(row)
        session.commit()
        session.expunge_all()
        got = session.scalar(select(ShapeChoice.evidence))
        text = session.scalar(select(cast(ShapeChoice.evidence, Text)))
    assert _same(got, json.loads(text))
    assert got["levels"] == doc["levels"] and got["n"] == 2**40
    assert not sqlite or math.isnan(got["old"])


def test_long_fractions_are_read_by_orjson_bit_for_bit(monkeypatch):
    """Floats whose shortest form has 19 or more fraction digits (below 0.01: leading zeros,
    as in the stored analyses) are read by orjson — the same values as ``json.loads``, bit for
    bit; 19 digits in a row elsewhere (an integer beyond 64 bits, a float's integer part or
    exponent) still go to the standard library."""
    rng = np.random.default_rng(19)
    floats = np.concatenate([
        10.0 ** rng.uniform(-4, -2, 20_000), -(10.0 ** rng.uniform(-4, -2, 5_000)),
        rng.uniform(0, 1e-3, 5_000),
    ])  # fmt: skip
    texts = [json.dumps(float(x)) for x in floats]
    long = [t for t in texts if any(len(r) >= 19 for r in t.split(".")[1:])]
    assert len(long) > 20_000
    doc = json.dumps({"levels": [float(x) for x in floats[:3000]], "n": 12})
    seen = []
    real = json.loads
    monkeypatch.setattr(json_codec.json, "loads", lambda t: seen.append(t) or real(t))
    for t in [*texts, doc]:
        assert _same(json_codec.loads(t), real(t)), t
        assert _same(json_codec.loads(t.encode()), real(t)), t
    assert seen == []  # every one read by orjson
    for t in (json.dumps(2**70), json.dumps([1, -(2**70)]), "12345678901234567890.5",
              "1e0000000000000000000001", '{"a": 10000000000000000000}'):  # fmt: skip
        assert _same(json_codec.loads(t), real(t)), t
    assert len(seen) == 5
