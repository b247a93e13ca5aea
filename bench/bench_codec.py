"""Benchmark: the CAN codec, cantools' own Message.encode/decode against the compiled layouts
(stepclimb_ros.core.frame_codec), per DBC message, and MotorProtocol's four per-frame calls.

Issue 21: cantools stays the source of truth, the per-frame work is compiled once at load. The
figures are medians of batches, in microseconds, and the ratio compiled / cantools measured in the
same run (these machines differ 2-3x in speed). Prints figures; asserts nothing.

    .venv/bin/python bench/bench_codec.py      # also in `make bench`
"""

from __future__ import annotations

import functools
import statistics
from typing import TYPE_CHECKING, cast

import cantools
from results import entry, measure, record  # bench/ is on sys.path when run as a script

from stepclimb_ros.core.can_protocol import MotorProtocol, WheelCommand, WheelFeedback, default_ids
from stepclimb_ros.core.frame_codec import CompiledMessage
from stepclimb_ros.share import default_dbc_path

if TYPE_CHECKING:
    from collections.abc import Callable

BATCH, SAMPLES = 200, 200
WHEELS = [f"wheel_{k}" for k in range(1, 8)]


def median_us(call: Callable[[], object]) -> float:
    return statistics.median(measure(call, BATCH, SAMPLES))


def main() -> None:
    database = cantools.database.load_file(str(default_dbc_path()))
    assert isinstance(database, cantools.database.can.Database)
    entries = []
    print("per message, median us (cantools -> compiled, ratio):")
    for message in database.messages:
        compiled = CompiledMessage(message)
        values = {s.name: float(cast("float", s.conversion.raw_to_scaled(1, False))) for s in message.signals}
        payload = compiled.encode(values)
        encode = (
            median_us(functools.partial(message.encode, values, scaling=True, strict=False)),
            median_us(functools.partial(compiled.encode, values)),
        )
        decode = (
            median_us(functools.partial(message.decode, payload, decode_choices=False, scaling=True)),
            median_us(functools.partial(compiled.decode, payload)),
        )
        for verb, (slow, fast) in (("encode", encode), ("decode", decode)):
            print(f"  {message.name:18s} {verb}: {slow:5.2f} -> {fast:5.2f} us ({fast / slow:.2f})")
            entries.append(entry(f"codec {message.name} {verb}", fast, "us", slow))

    protocol = MotorProtocol(default_dbc_path(), default_ids(WHEELS, 0x100), default_ids(WHEELS, 0x180))
    command = WheelCommand("wheel_1", 1.234, True, 3)
    feedback = WheelFeedback("wheel_1", 2.5, 10.2, True, frozenset(), 5)
    command_frame = protocol.encode_command(command)
    feedback_frame = protocol.encode_feedback(feedback)
    calls = {
        "encode_command": lambda: protocol.encode_command(command),
        "decode_command": lambda: protocol.decode_command(*command_frame),
        "encode_feedback": lambda: protocol.encode_feedback(feedback),
        "decode feedback": lambda: protocol.decode(*feedback_frame),
    }
    print("MotorProtocol, median us per frame, cantools only -> compiled (each wheel, each control period):")
    compiled_layouts = dict(protocol._compiled)
    totals = [0.0, 0.0]
    for name, call in calls.items():
        protocol._compiled.clear()  # cantools codes every message, as before the compiled codec
        slow = median_us(call)
        protocol._compiled.update(compiled_layouts)
        fast = median_us(call)
        totals[0] += slow
        totals[1] += fast
        print(f"  {name:16s} {slow:5.2f} -> {fast:5.2f} us ({fast / slow:.2f})")
        entries.append(entry(f"MotorProtocol {name}", fast, "us", slow))
    per_ms = [7 * total * 0.2 for total in totals]  # 7 wheels at 200 Hz: 1.4 wheel periods per simulated ms
    print(f"  all four, 7 wheels at 200 Hz: {per_ms[0]:.1f} -> {per_ms[1]:.1f} us per simulated ms")
    entries.append(entry("MotorProtocol per simulated ms", per_ms[1], "us", per_ms[0]))
    record(entries)


if __name__ == "__main__":
    main()
