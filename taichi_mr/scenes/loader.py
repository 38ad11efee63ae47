"""Loading scenes: built-in names or TOML files, dotted-key overrides, clear messages.

A scene is named either by a built-in name (a file ``library/<name>.toml`` next to
this module) or by the path of a TOML file. Overrides are applied to the raw table
before validation, so an override may supply a required key. Every problem (an
unreadable file, a TOML syntax error, an invalid value) becomes a
:class:`~taichi_mr.errors.SceneError` of one sentence.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from ..errors import SceneError
from .schema import BODY_KEYS, BY_PATH, VORTEX_KEYS, Scene, show, suggest

LIBRARY = Path(__file__).parent / "library"
_POSITION = re.compile(r"^(?P<what>.*) \(at (?:line (?P<line>\d+), column (?P<col>\d+)"
                       r"|(?P<end>end of document))\)$")


def builtin_names() -> list:
    """Names of the built-in scenes, sorted."""
    return sorted(p.stem for p in LIBRARY.glob("*.toml"))


def list_scenes() -> list:
    """(name, description) of every built-in scene."""
    return [(name, str(read_toml(LIBRARY / f"{name}.toml").get("description", "")))
            for name in builtin_names()]


def read_toml(path) -> dict:
    """The table of a TOML file; SceneError naming the file (and line) on failure."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise SceneError(f"scene file {str(path)!r} does not exist.") from None
    except OSError as err:
        raise SceneError(f"cannot read scene file {str(path)!r}: "
                         f"{(err.strerror or str(err)).lower()}.") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw[:err.start].count(b"\n") + 1
        raise SceneError(f"scene file {str(path)!r} is not UTF-8 text (invalid byte at "
                         f"line {line}).") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"scene file {str(path)!r} is not valid TOML: "
                         f"{_describe_toml_error(str(err))}.") from None
    except RecursionError:
        raise SceneError(f"scene file {str(path)!r} nests arrays or tables too deeply.") from None


def _describe_toml_error(message: str) -> str:
    match = _POSITION.match(message)
    if match is None:
        return message.rstrip(".")
    what = match["what"][:1].lower() + match["what"][1:]
    if match["end"]:
        return f"{what} at the end of the file"
    return f"{what} at line {match['line']}, column {match['col']}"


def load_scene(name_or_path, overrides=None) -> Scene:
    """A validated scene from a built-in name or a TOML path, with dotted-key overrides.

    ``overrides`` maps dotted keys (``"discretization.h"``,
    ``"initial.vortex.0.peak"``) to values; see :func:`parse_override` for values
    given as text.
    """
    text = str(name_or_path)
    known = builtin_names()
    if text in known and not isinstance(name_or_path, Path) and not Path(text).is_file():
        name = label = text
        path = LIBRARY / f"{name}.toml"
    elif isinstance(name_or_path, Path) or Path(text).exists() or text.endswith(".toml") \
            or "/" in text:
        path = Path(text)
        name, label = path.stem, text
    else:
        raise SceneError(f"unknown scene {show(text)}.{suggest(text, known, cutoff=0.5)} "
                         f"Built-in scenes: {', '.join(known)}.")
    data = read_toml(path)
    try:
        return Scene.from_dict(data, name=name, source=str(path), overrides=overrides)
    except SceneError as err:
        raise SceneError(f"{label}: {err}") from None


def parse_override(text: str) -> tuple:
    """("dotted.key", value) from ``key=value`` as given to ``--set``.

    The value is read as a TOML value (``0.05``, ``true``, ``[1, 2]``, ``"x"``),
    except for string-typed keys, which take the text as it is; text that is not a
    TOML value is kept as a string (so that validation names the key).
    """
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise SceneError(f"--set expects key=value, not {show(text)}.")
    value = value.strip()
    if _key_kind(key) == "str" or "\n" in value:
        return key, value
    try:
        return key, tomllib.loads(f"value = {value}")["value"]
    except tomllib.TOMLDecodeError:
        return key, value


def _key_kind(path: str):
    """The schema type of a dotted key (vortex keys as initial.vortex.N.name, body keys
    as body.N.name), or None."""
    if path in BY_PATH:
        return BY_PATH[path].kind
    parts = path.split(".")
    if len(parts) == 4 and parts[:2] == ["initial", "vortex"] and parts[3] in VORTEX_KEYS:
        return VORTEX_KEYS[parts[3]].kind
    if len(parts) == 3 and parts[0] == "body" and parts[2] in BODY_KEYS:
        return BODY_KEYS[parts[2]].kind
    return None
