"""Settings schemas: one per core object, ROS-free, so a node, the params file and the experiment
runner all read the same names, defaults, ranges and units.

A :class:`Setting` is one parameter: name, default, unit, description, and either a numeric range
or a set of choices, and whether changing it at run time is safe. A :class:`Schema` is the
settings of one core object; it fills defaults and validates values, raising
:class:`~stepclimb_ros.core.errors.SettingError` with the name and the value. The nodes declare
their ROS parameters from the schemas (descriptors with the ranges, read-only where unsafe,
validated on set), and ``config/stepclimb.yaml`` carries every setting with its default in a
section per node (a test keeps the two equal).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from stepclimb_ros.core.errors import SettingError

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator, Mapping, Sequence

Value = bool | int | float | str | list[int] | list[str]
"""What a ROS 2 parameter can hold here."""
FUTURE_STAMP_TOLERANCE = 0.5
"""s a message's stamp may lie ahead of the receiver's clock (two computers on one robot, kept
within milliseconds by chrony or NTP, and the stamping latency); further ahead it is refused."""
MAX_MESSAGE_ENTRIES = 64
"""A message naming more wheels or joints than this is refused before it is read: no vehicle this
package describes has more than a few dozen, and one 100,000-name message once put 1 MB into a
log line and every diagnostics message after it."""
BRIEF_ITEMS = 8


_ROLE = re.compile(r":(?:class|func|meth|mod|attr|data|exc|ref):`(~?)([^`<]*?)(?:\s*<[^>]*>)?`")


TEXT_LIMIT = 1000
"""Characters of a message, status text or error line beyond which the rest is cut, and counted:
a 50 MB bad value once made a 52 MB error line."""


def cut(text: str, limit: int = TEXT_LIMIT) -> str:
    """``text``, or its first ``limit`` characters and how many more there were."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text) - limit:,} more characters)"


def error_line(prog: str, error: object) -> str:
    """A tool's one-line error, ``PROG: error: ...``, cut to a readable length."""
    return f"{prog}: error: {cut(str(error))}"


def plain_text(doc: str) -> str:
    """A docstring as ``--help`` prints it: a reST role becomes its target as Sphinx shows it (the
    last part after ``~``, the whole name otherwise), and double backquotes go."""
    text = _ROLE.sub(lambda match: match.group(2).rsplit(".", 1)[-1] if match.group(1) else match.group(2), doc)
    return text.replace("``", "")


def brief(items: Sequence[object], limit: int = BRIEF_ITEMS) -> str:
    """``items`` for a log line or a status: the first ``limit`` and how many more, so that no
    message can make a report of unbounded size."""
    shown = [repr(item)[:80] for item in list(items[:limit])]
    more = len(items) - len(shown)
    return "[" + ", ".join(shown) + (f", ... and {more} more" if more > 0 else "") + "]"


@dataclass(frozen=True)
class Setting:
    name: str
    default: Value
    description: str
    unit: str = ""
    range: tuple[float, float] | None = None
    """Inclusive bounds of a number (or of every item of a list of numbers)."""
    choices: tuple[str, ...] = ()
    read_only: bool = False
    """Fixed for the life of a node: changing it at run time is unsafe or meaningless."""

    @property
    def text(self) -> str:
        """The description with the unit, the range or the choices, for a parameter descriptor."""
        extra = []
        if self.unit:
            extra.append(self.unit)
        if self.choices:
            extra.append("one of " + ", ".join(self.choices))
        if not self.read_only:
            extra.append("settable at run time")
        return self.description + (f" ({'; '.join(extra)})" if extra else "")

    def check(self, value: Any) -> Value:
        """``value`` if it fits this setting (an int is taken for a float), else a SettingError
        naming the setting and the value."""
        default = self.default
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise SettingError(f"{self.name} = {value!r}: expected true or false")
            return value
        if isinstance(default, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise SettingError(f"{self.name} = {value!r}: expected a number{self._range_text()}")
            if isinstance(default, int) and not isinstance(value, int):
                raise SettingError(f"{self.name} = {value!r}: expected a whole number{self._range_text()}")
            self._check_number(value)
            return float(value) if isinstance(default, float) else value
        if isinstance(default, str):
            if not isinstance(value, str):
                raise SettingError(f"{self.name} = {value!r}: expected a string")
            if self.choices and value not in self.choices:
                raise SettingError(f"{self.name} = {value!r}: expected one of {list(self.choices)}")
            return value
        if not isinstance(value, (list, tuple)):
            raise SettingError(f"{self.name} = {value!r}: expected a list")
        items = list(value)
        item_type = str if default and isinstance(default[0], str) else int
        if not all(isinstance(v, item_type) and not isinstance(v, bool) for v in items):
            raise SettingError(
                f"{self.name} = {value!r}: expected a list of {'names' if item_type is str else 'whole numbers'}"
            )
        for item in items:
            if isinstance(item, int):
                self._check_number(item)
        return items

    def _check_number(self, value: float) -> None:
        if not math.isfinite(value):
            raise SettingError(f"{self.name} = {value!r}: expected a finite number{self._range_text()}")
        if self.range is not None and not self.range[0] <= value <= self.range[1]:
            raise SettingError(f"{self.name} = {value!r}: outside {self._range_text().strip(', ')}")

    def _range_text(self) -> str:
        if self.range is None:
            return ""
        low, high = self.range
        return f", {low:g} .. {high:g}{' ' + self.unit if self.unit else ''}"


def input_source(source: str, accept: str, default: str, used: str, otherwise: str) -> tuple[Setting, Setting]:
    """The two settings of a guarded input (``nodes.inputs.SourceGuard``): ``source``, the node
    whose messages are ``used`` (default ``default``), and ``accept``, off by default: while any
    other node publishes on it, ``otherwise`` happens."""
    return (
        Setting(source, default, f"the node, in this node's namespace, whose {used}"),
        Setting(accept, False, f"use other publishers too; off: while any other node publishes on it, {otherwise}"),
    )


class Schema:
    """The settings of one core object, by name, in declaration order."""

    def __init__(self, *settings: Setting) -> None:
        self.settings = {setting.name: setting for setting in settings}

    def __iter__(self) -> Iterator[Setting]:
        return iter(self.settings.values())

    def __getitem__(self, name: str) -> Setting:
        return self.settings[name]

    def __contains__(self, name: object) -> bool:
        return name in self.settings

    def __add__(self, other: Schema) -> Schema:
        return Schema(*self, *other)

    def number(self, name: str) -> float:
        """The default of a numeric setting, as a float (for a dataclass field's default)."""
        value = self.settings[name].default
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SettingError(f"{name}: the default {value!r} is not a number")
        return float(value)

    def flag(self, name: str) -> bool:
        value = self.settings[name].default
        if not isinstance(value, bool):
            raise SettingError(f"{name}: the default {value!r} is not true or false")
        return value

    def defaults(self) -> dict[str, Value]:
        return {setting.name: setting.default for setting in self}

    def values(self, given: Mapping[str, Any]) -> dict[str, Any]:
        """Every setting: the checked value from ``given`` where it has one, else the default.
        Keys of ``given`` outside the schema (the rest of a params file) are ignored."""
        return {
            setting.name: setting.check(given[setting.name]) if setting.name in given else setting.default
            for setting in self
        }

    def prefixed(self, prefix: str) -> Schema:
        """The same settings under ``prefix.`` (per-wheel gains, per-joint calibration)."""
        return Schema(
            *(
                Setting(f"{prefix}.{s.name}", s.default, s.description, s.unit, s.range, s.choices, s.read_only)
                for s in self
            )
        )

    @staticmethod
    def each(schema: Schema, prefixes: Iterable[str]) -> Schema:
        """``schema`` once under every prefix."""
        result = Schema()
        for prefix in prefixes:
            result = result + schema.prefixed(prefix)
        return result
