"""ROS 2 params files, read as rcl reads them, without rclpy: the ``/**`` section and a node's own
section merged into flat parameter names; a YAML error, a key given twice, a file or a list too
large, and a list rcl would refuse (mixed types, nested) named with their line. The package's own
files are found by :mod:`stepclimb_ros.share`, outside the core."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from stepclimb_ros.core.errors import ParamsFileError

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested YAML mapping -> flat ROS 2 parameter names joined with dots."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict):
            flat.update(flatten(value, name))
        else:
            flat[name] = value
    return flat


def load_params_file(path: str | Path, node_name: str | None = None) -> dict[str, Any]:
    """Read a ROS 2 params file into flat parameter names.

    The ``/**`` section applies to every node; a section named after ``node_name`` (with or without
    a leading slash) overrides it, as ``--ros-args --params-file`` does.
    """
    return load_params_sections(path, [node_name])[node_name]


def load_params_sections(path: str | Path, node_names: Sequence[str | None]) -> dict[str | None, dict[str, Any]]:
    """:func:`load_params_file` for several nodes (None: the ``/**`` section alone), reading the
    file once."""
    path = Path(path)
    document = read_params_document(path)
    return {node_name: _node_parameters(path, document, node_name) for node_name in node_names}


def _load_yaml(text: str) -> Any:
    """The document, with libyaml's safe parser where PyYAML has it (a tenth of the pure-Python
    one's time), refusing a key given twice in one mapping: YAML's loaders keep the second
    silently, and a params file with ``mode`` twice would run on whichever came last."""
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)(text)
    try:
        node = loader.get_single_node()
        pending = [node] if node is not None else []
        while pending:
            current = pending.pop()
            if isinstance(current, yaml.MappingNode):
                seen: dict[str, int] = {}
                for key, value in current.value:
                    if isinstance(key, yaml.ScalarNode):
                        if key.value in seen:
                            raise yaml.constructor.ConstructorError(
                                None,
                                None,
                                f"key {key.value!r} is given twice (first at line {seen[key.value] + 1})",
                                key.start_mark,
                            )
                        seen[key.value] = key.start_mark.line
                    pending.append(value)
            elif isinstance(current, yaml.SequenceNode):
                pending.extend(current.value)
        return loader.construct_document(node) if node is not None else None
    finally:
        loader.dispose()


MAX_PARAMS_FILE_BYTES = 1 << 20
"""A params file larger than 1 MiB is refused unread: the package's own is 14 kB, and a 50 MB one
took 3.1 GB and over a minute to parse."""
MAX_LIST_ITEMS = 1000
"""Items a list in a params file may hold (the longest the package reads holds one entry per
wheel, or per step of ``simulation.MAX_STEPS``)."""


def read_params_document(path: str | Path) -> dict[str, Any]:
    """A params file's YAML as a mapping of node sections, or a :class:`ParamsFileError` with the
    line and column of what is wrong (rcl's own parser says neither clearly), or naming a file or
    a list beyond :data:`MAX_PARAMS_FILE_BYTES` or :data:`MAX_LIST_ITEMS`."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_PARAMS_FILE_BYTES:
            raise ParamsFileError(
                f"params file {str(path)!r} is {size:,} bytes: more than {MAX_PARAMS_FILE_BYTES:,}, far beyond any "
                "params file of this package; refused unread"
            )
        document = _load_yaml(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ParamsFileError(f"cannot read params file {str(path)!r}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ParamsFileError(f"params file {str(path)!r} is not UTF-8 text (byte {exc.start}: {exc.reason})") from exc
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" at line {where.line + 1}, column {where.column + 1}" if where is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ParamsFileError(f"params file {str(path)!r} is not valid YAML{at}: {problem}") from exc
    if not isinstance(document, dict):
        raise ParamsFileError(
            f"params file {str(path)!r}: expected a mapping of node names, got {type(document).__name__}"
        )
    _check_list_lengths(path, "", document)
    return document


def _check_list_lengths(path: Path, prefix: str, value: Any) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _check_list_lengths(path, f"{prefix}.{key}" if prefix else str(key), item)
    elif isinstance(value, list):
        if len(value) > MAX_LIST_ITEMS:
            raise ParamsFileError(
                f"params file {str(path)!r}: {prefix} has {len(value):,} items: at most {MAX_LIST_ITEMS}"
            )
        for item in value:
            _check_list_lengths(path, prefix, item)


def check_rcl_lists(path: str | Path, document: dict[str, Any]) -> None:
    """What rcl's params-file parser refuses with a traceback and a log line, named with its key: a
    list whose items are not all of one type (``[1, 2.5]`` and ``[1, "a"]`` alike), or a list in a
    list."""

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for key, item in value.items():
                walk(f"{prefix}.{key}" if prefix else str(key), item)
        elif isinstance(value, list):
            kinds = {type(item).__name__ for item in value}
            if any(isinstance(item, (list, dict)) for item in value):
                raise ParamsFileError(
                    f"params file {str(path)!r}: {prefix} = {str(value)[:200]}: a list in a list (ROS 2 parameters are "
                    "flat lists)"
                )
            if len(kinds) > 1:
                raise ParamsFileError(
                    f"params file {str(path)!r}: {prefix} = {str(value)[:200]}: items of types {sorted(kinds)}; a ROS "
                    "2 list holds one type (write 1.0, not 1, beside 2.5)"
                )

    for section, body in document.items():
        if isinstance(body, dict):
            walk(f"{section}", body.get("ros__parameters", {}))


def _node_parameters(path: Path, document: dict[str, Any], node_name: str | None) -> dict[str, Any]:
    sections = ["/**", "**"]
    if node_name:
        sections += [node_name, "/" + node_name.lstrip("/")]
    merged: dict[str, Any] = {}
    for section in sections:
        body = document.get(section)
        if body is None:
            continue
        if not isinstance(body, dict) or not isinstance(body.get("ros__parameters"), dict):
            raise ParamsFileError(f"params file {str(path)!r}: section {section!r} has no 'ros__parameters' mapping")
        merged.update(flatten(body["ros__parameters"]))
    if not merged:
        raise ParamsFileError(f"params file {str(path)!r} has no '/**' section with ros__parameters")
    return merged
