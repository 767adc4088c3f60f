"""The columnar JSON kernel against Python's json module (hypothesis-generated documents)."""

from __future__ import annotations

import json
import math
import struct

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from importers import _jsonscan as js
from importers.mcap_file import flatten

KEYS = st.text(
    alphabet=st.characters(codec="utf-8", exclude_characters='.[]"\\'), min_size=1, max_size=12
)
LEAVES = (
    st.floats(allow_nan=False, allow_infinity=False)
    | st.integers(min_value=-(2**53), max_value=2**53)
    | st.booleans()
    | st.none()
    | st.text(max_size=8)
)
DOCS = st.recursive(
    LEAVES,
    lambda kids: st.lists(kids, max_size=5) | st.dictionaries(KEYS, kids, max_size=5),
    max_leaves=30,
)


def records(payloads: list[bytes], channel: int = 1) -> np.ndarray:
    """Message records as they sit in a decompressed MCAP chunk (MCAP spec, opcode 0x05)."""
    out = []
    for i, data in enumerate(payloads):
        body = struct.pack("<HIQQ", channel, i, 1000 + i, 1000 + i) + data
        out.append(bytes([5]) + struct.pack("<Q", len(body)) + body)
    return np.frombuffer(b"".join(out), dtype=np.uint8)


def decode(payloads: list[bytes], paths: list[str]) -> tuple[np.ndarray, np.ndarray]:
    buf = records(payloads)
    count, _offs, _ops, status = js.scan_records(buf)
    assert status == js.OK and count == len(payloads)
    chan = np.full(65536, -1, dtype=np.int32)
    chan[1] = 0
    wanted = np.zeros((1, max(len(paths), 1)), dtype=np.uint64)
    wanted[0, : len(paths)] = [js.path_hash(p) for p in paths]
    out = js.decode_messages(
        buf, js.message_offsets(buf, count), chan, np.array([True]), wanted, np.array([len(paths)])
    )
    return out[2][: len(paths)].T, out[5]


@settings(max_examples=60, deadline=None)
@given(
    st.dictionaries(KEYS, DOCS, min_size=1, max_size=6), st.sampled_from([None, 1]), st.booleans()
)
def test_kernel_matches_json_loads(doc: dict, indent: int | None, compact: bool) -> None:
    text = json.dumps(doc, indent=indent, separators=(",", ":") if compact else None)
    leaves = flatten(json.loads(text))
    paths = list(leaves)
    values, bad = decode([text.encode()], paths)
    assert not bad.any()
    expected = np.array([np.nan if v is None else float(v) for v in leaves.values()])
    # numbers: mantissa * 10**e in float64, within 2 ulp of the correctly rounded value
    # (see importers/_jsonscan.py); integers up to 2**53 and bools are exact
    np.testing.assert_allclose(values[0], expected, rtol=4.5e-16, atol=0, equal_nan=True)


@given(
    st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), min_size=1, max_size=40)
)
def test_numbers_within_two_ulp(xs: list[float]) -> None:
    text = json.dumps({"v": xs}).encode()
    values, _ = decode([text], [f"v[{i}]" for i in range(len(xs))])
    exp = np.array(xs)
    with np.errstate(over="ignore"):  # spacing of the largest float is inf
        ulp = np.spacing(np.abs(exp))
    assert np.all(np.abs(values[0] - exp) <= 2 * ulp + 5e-324)


def test_key_order_and_unwanted_keys_do_not_matter() -> None:
    a = b'{"x": 1.5, "noise": {"deep": [1, 2, {"x": 9}]}, "y": [0.25, -2e-3]}'
    b = b'{"y": [0.25, -2e-3], "x": 1.5, "extra": "s\\"}{["}'
    values, bad = decode([a, b], ["x", "y[1]", "noise.deep[2].x"])
    assert not bad.any()
    np.testing.assert_array_equal(values[0], [1.5, -2e-3, 9.0])
    np.testing.assert_array_equal(values[1], [1.5, -2e-3, np.nan])


def test_malformed_json_is_flagged() -> None:
    payloads = [b'{"x": 1}', b'{"x": 1', b'{"x": }', b'["x" 1]', b'{"x": 2}']
    values, bad = decode(payloads, ["x"])
    np.testing.assert_array_equal(bad, [False, True, True, True, False])
    assert values[4, 0] == 2.0


def test_truncated_record_framing() -> None:
    buf = records([b'{"x": 1}', b'{"x": 2}'])
    count, _, _, status = js.scan_records(buf[:-3])
    assert status == js.BAD_FRAMING and count == 1


def _vary(obj: object, rng: np.random.Generator) -> object:
    """The same document shape with other numbers (and sometimes other strings/bools)."""
    if isinstance(obj, bool):
        return bool(rng.integers(2)) if rng.random() < 0.2 else obj
    if isinstance(obj, int):
        return int(rng.integers(-(10**12), 10**12))
    if isinstance(obj, float):
        return float(rng.standard_normal() * 10.0 ** rng.integers(-30, 30))
    if isinstance(obj, str):
        return obj + "x" if rng.random() < 0.1 else obj
    if isinstance(obj, list):
        return [_vary(v, rng) for v in obj]
    if isinstance(obj, dict):
        return {k: _vary(v, rng) for k, v in obj.items()}
    return obj


@settings(max_examples=25, deadline=None)
@given(st.dictionaries(KEYS, DOCS, min_size=1, max_size=6), st.integers(0, 2**32 - 1))
def test_template_fast_path_matches_json_loads(doc: dict, seed: int) -> None:
    """Many messages of one shape (the template path) with a few of another shape mixed in
    (fallback and re-learning); every value must equal json.loads' value."""
    rng = np.random.default_rng(seed)
    other = {"other": 1.0, **doc}
    docs = [_vary(other if i % 7 == 3 else doc, rng) for i in range(40)]
    texts = [json.dumps(d).encode() for d in docs]
    paths = sorted({p for d in docs for p in flatten(json.loads(json.dumps(d)))})
    values, bad = decode(texts, paths)
    assert not bad.any()
    for row, d in zip(values, docs, strict=True):
        leaves = flatten(json.loads(json.dumps(d)))
        exp = np.array([np.nan if leaves.get(p) is None else float(leaves[p]) for p in paths])
        # 2 ulp as above; absent paths are NaN
        np.testing.assert_allclose(row, exp, rtol=4.5e-16, atol=0, equal_nan=True)


def _documented_value(sign: str, int_digits: str, frac_digits: str, exp: int) -> float:
    """The kernel's documented rule in plain Python: the first 18 significant digits form an
    integer mantissa (later ones dropped), then one float64 multiplication or division by
    10**k (two divisions past 10**308)."""
    digits = int_digits + frac_digits
    sig = digits.lstrip("0")
    kept = sig[:18]
    mant = int(kept) if kept else 0
    exp10 = (len(sig) - len(kept)) - len(frac_digits) + exp
    v = float(mant)
    if mant == 0:
        v = 0.0
    elif exp10 >= 0:
        v = math.inf if exp10 > 308 else v * 10.0**exp10
    elif -exp10 <= 308:
        v = v / 10.0 ** (-exp10)
    elif -exp10 <= 616:
        v = v / 10.0**308 / 10.0 ** (-exp10 - 308)
    else:
        v = 0.0
    return -v if sign == "-" else v


DIGITS = st.text(alphabet="0123456789", max_size=30)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["", "-"]), DIGITS, DIGITS, st.integers(-420, 420), st.booleans()
        ),
        min_size=1,
        max_size=12,
    )
)
def test_long_digit_runs_follow_the_documented_rule(numbers: list) -> None:
    """Digit runs of every length (eight at a time in the kernel) give exactly the value of
    the documented 18-digit rule, in the full parser and on the template path."""
    texts, expected = [], []
    for sign, ip, fp, exp, with_exp in numbers:
        ip = ip or "0"
        text = sign + ip + (f".{fp}" if fp else "") + (f"e{exp}" if with_exp else "")
        texts.append(text)
        expected.append(_documented_value(sign, ip, fp, exp if with_exp else 0))
    # one message per number, all of one shape: the first is parsed in full, the rest on the
    # template path
    payloads = [b'{"a": {"x": ' + t.encode() + b', "n": 7}}' for t in texts]
    values, bad = decode(payloads, ["a.x"])
    assert not bad.any()
    got = values[:, 0]
    assert got.tobytes() == np.array(expected).tobytes(), list(
        zip(texts, got, expected, strict=True)
    )
