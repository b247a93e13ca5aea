"""The DBC's frame layouts compiled once, for the per-frame work.

cantools stays the source of truth: it parses the DBC, and the scaling is cantools' arithmetic,
written out for each signal from its ``conversion`` (``round((value - offset) / scale)`` to encode,
``raw * scale + offset`` to decode; any other conversion is called as cantools' own method). What
is compiled is the rest: a message's signals become one expression of shifts and masks on the frame
read as one little-endian integer, generated as Python source once at load, the way rosbags
precompiles its serialisers. A property test (hypothesis, every signal over its whole range) shows
it gives cantools' bytes and values; ``bench/bench_codec.py`` prints both speeds.

A message this does not compile (a big-endian, floating-point, enumerated or multiplexed signal)
raises :class:`NotCompilable`; :mod:`stepclimb_ros.core.can_protocol` keeps cantools for it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from cantools.database.conversion import IdentityConversion, LinearConversion

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping

    import cantools


class NotCompilable(ValueError):
    """A message whose layout this codec does not handle; cantools codes it."""


class OutOfRange(ValueError):
    """A decoded signal outside its DBC range: ``signal``, ``value``, ``minimum``, ``maximum``."""

    def __init__(self, signal: str, value: float, minimum: float, maximum: float) -> None:
        super().__init__(f"{signal} = {value} outside [{minimum}, {maximum}]")
        self.signal, self.value, self.minimum, self.maximum = signal, value, minimum, maximum


def _to_raw(signal: Any, value: str, helpers: dict[str, Any]) -> str:
    """Source for the raw integer of ``value`` (an expression), as cantools' conversion computes it."""
    conversion = signal.conversion
    if isinstance(conversion, IdentityConversion):
        return f"round({value})"
    if isinstance(conversion, LinearConversion):
        return f"round(({value} - {conversion.offset!r}) / {conversion.scale!r})"
    name = f"to_raw_{len(helpers)}"
    helpers[name] = conversion.numeric_scaled_to_raw
    return f"int({name}({value}))"


def _to_scaled(signal: Any, raw: str, helpers: dict[str, Any]) -> str:
    conversion = signal.conversion
    if isinstance(conversion, IdentityConversion):
        return raw
    if isinstance(conversion, LinearConversion):
        return f"{raw} * {conversion.scale!r} + {conversion.offset!r}"
    name = f"to_scaled_{len(helpers)}"
    helpers[name] = conversion.raw_to_scaled
    return f"{name}({raw}, False)"


class CompiledMessage:
    """One DBC message's encoder and decoder: scaled values in, bytes out, and back."""

    def __init__(self, message: cantools.database.Message) -> None:
        if message.is_multiplexed() or message.is_container:
            raise NotCompilable(f"{message.name} is multiplexed")
        self.name, self.length = message.name, int(message.length)
        helpers: dict[str, Any] = {"OutOfRange": OutOfRange}
        packed, decoded, checks, encode_checks = [], [], [], []
        for index, signal in enumerate(message.signals):
            if signal.byte_order != "little_endian" or signal.is_float or signal.choices:
                raise NotCompilable(f"{message.name}.{signal.name}: only little-endian integer signals compile")
            if signal.start + signal.length > 8 * self.length:
                raise NotCompilable(f"{message.name}.{signal.name} runs past the frame")
            mask = (1 << signal.length) - 1
            raw = _to_raw(signal, f"values[{signal.name!r}]", helpers)
            packed.append(f"(({raw} & {mask:#x}) << {signal.start})")
            field = f"((word >> {signal.start}) & {mask:#x})"
            if signal.is_signed:  # two's complement: at or above the sign bit is negative
                field = f"(({field} ^ {1 << (signal.length - 1):#x}) - {1 << (signal.length - 1):#x})"
            decoded.append(f"    v{index} = {_to_scaled(signal, field, helpers)}")
            if signal.minimum is not None and signal.maximum is not None:
                low, high = signal.minimum, signal.maximum
                checks.append(
                    f"    if not {low!r} <= v{index} <= {high!r}:\n"
                    f"        raise OutOfRange({signal.name!r}, v{index}, {low!r}, {high!r})"
                )
                encode_checks.append(
                    f"    if not {low!r} <= values[{signal.name!r}] <= {high!r}:\n"
                    f"        raise OutOfRange({signal.name!r}, values[{signal.name!r}], {low!r}, {high!r})"
                )
        names = ", ".join(f"{s.name!r}: v{i}" for i, s in enumerate(message.signals))
        source = (
            "def encode(values, check):\n    if check:\n"
            + ("\n".join("    " + line for c in encode_checks for line in c.split("\n")) or "        pass")
            + f"\n    return ({' | '.join(packed) or '0'}).to_bytes({self.length}, 'little')\n\n"
            "def decode(data, check):\n    word = int.from_bytes(data, 'little')\n"
            + "\n".join(decoded)
            + "\n    if check:\n"
            + ("\n".join("    " + line for c in checks for line in c.split("\n")) or "        pass")
            + f"\n    return {{{names}}}\n"
        )
        namespace = dict(helpers)
        exec(compile(source, f"<frame codec {message.name}>", "exec"), namespace)  # our own source, from the DBC
        self.source = source
        """The generated Python, for reading (``print(codec.source)``)."""
        self._encode: Callable[[Mapping[str, float], bool], bytes] = namespace["encode"]
        self._decode: Callable[[bytes, bool], dict[str, float]] = namespace["decode"]

    def encode(self, values: Mapping[str, float], check: bool = False) -> bytes:
        """The payload for scaled ``values`` (one per signal), as cantools' ``encode(values,
        scaling=True, strict=False)`` gives it for values inside each signal's range; unused bits
        are 0. A missing signal raises KeyError; with ``check`` (cantools' ``strict``), a value
        outside its signal's DBC range raises :class:`OutOfRange`."""
        return self._encode(values, check)

    def decode(self, data: bytes, check: bool = True) -> dict[str, float]:
        """Scaled values by signal name, as cantools' ``decode(data, decode_choices=False,
        scaling=True)`` gives them; ``data`` must have the message's length. With ``check``, a
        value outside its signal's DBC range raises :class:`OutOfRange`."""
        return self._decode(data, check)
