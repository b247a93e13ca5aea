"""The compiled codec against cantools, its source of truth: the same bytes and the same values for
every signal over its whole range, the way cantools' own tests round-trip encode and decode."""

from __future__ import annotations

import math
from typing import Any, cast

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stepclimb_ros.core.frame_codec import CompiledMessage, NotCompilable, OutOfRange
from stepclimb_ros.share import default_dbc_path

DATABASE = cantools.database.load_file(str(default_dbc_path()))
assert isinstance(DATABASE, cantools.database.can.Database)
MESSAGES = {message.name: message for message in DATABASE.messages}


def _limits(signal: cantools.database.can.Signal) -> tuple[float, float]:
    assert signal.minimum is not None and signal.maximum is not None, f"{signal.name} has a DBC range"
    return float(signal.minimum), float(signal.maximum)


def _scaled_values(message: cantools.database.Message) -> st.SearchStrategy[dict[str, float]]:
    """Every signal anywhere in its DBC range: a value on the raw grid (what a frame can carry) or
    any float between the limits (what a caller passes, rounded by the codec)."""
    per_signal: dict[str, st.SearchStrategy[Any]] = {}
    for signal in message.signals:
        low, high = _limits(signal)
        raw_low = math.ceil((low - signal.offset) / signal.scale - 1e-9)
        raw_high = math.floor((high - signal.offset) / signal.scale + 1e-9)
        on_grid = st.integers(raw_low, raw_high).map(signal.conversion.raw_to_scaled)
        if signal.scale == 1 and signal.offset == 0:
            per_signal[signal.name] = on_grid
        else:
            per_signal[signal.name] = on_grid | st.floats(low, high, allow_nan=False)
    return st.fixed_dictionaries(per_signal)


@pytest.mark.parametrize("name", sorted(MESSAGES))
@settings(max_examples=400, deadline=None)
@given(data=st.data())
def test_encoding_gives_cantools_bytes(name, data) -> None:
    message = MESSAGES[name]
    values = data.draw(_scaled_values(message))
    expected = bytes(message.encode(values, scaling=True, strict=True))
    assert CompiledMessage(message).encode(values) == expected
    assert CompiledMessage(message).encode(values, check=True) == expected


@pytest.mark.parametrize("name", sorted(MESSAGES))
@settings(max_examples=400, deadline=None)
@given(data=st.data())
def test_decoding_any_payload_gives_cantools_values(name, data) -> None:
    """Every bit pattern of the frame's length, including raw values outside the DBC range."""
    message = MESSAGES[name]
    payload = data.draw(st.binary(min_size=message.length, max_size=message.length))
    expected = message.decode(payload, decode_choices=False, scaling=True)
    decoded = CompiledMessage(message).decode(payload, check=False)
    assert decoded == expected
    assert [type(v) for v in decoded.values()] == [type(v) for v in expected.values()]
    in_range = all(_limits(s)[0] <= float(cast("float", expected[s.name])) <= _limits(s)[1] for s in message.signals)
    if in_range:
        assert CompiledMessage(message).decode(payload) == expected
    else:
        with pytest.raises(OutOfRange):
            CompiledMessage(message).decode(payload)


def test_out_of_range_values_are_refused_when_checked() -> None:
    message = MESSAGES["FrontJointSensors"]
    with pytest.raises(OutOfRange, match=r"FrontPitch = 4\.0 outside \[-3\.2768, 3\.2767\]"):
        CompiledMessage(message).encode({"FrontPitch": 4.0, "FrontRoll": 0.0}, check=True)
    with pytest.raises(OutOfRange, match="FrontRoll = nan"):
        CompiledMessage(message).encode({"FrontPitch": 0.0, "FrontRoll": math.nan}, check=True)


def test_a_layout_it_does_not_handle_is_left_to_cantools() -> None:
    big_endian = cantools.database.can.Database(
        messages=[
            cantools.database.can.Message(
                frame_id=1,
                name="Motorola",
                length=2,
                signals=[cantools.database.can.Signal("S", start=7, length=16, byte_order="big_endian")],
            )
        ]
    )
    with pytest.raises(NotCompilable, match="little-endian"):
        CompiledMessage(big_endian.messages[0])
