"""Where a bake's settings come from: layers, each overriding the one before.

    BakeSettings' defaults
    < the config file: ``cubebake.toml`` (its top-level keys) or ``[tool.cubebake]`` of a
      ``pyproject.toml``, the nearest one found upward from the working folder (:func:`find_config`)
    < a manifest's ``[defaults]``, then its asset's own keys (:mod:`cubebake.manifest`)
    < the command line's flags (or the ``overrides`` of :func:`settings_from_config`).

A layer is a table of BakeSettings field names (``alpha_max`` or ``alpha-max``) and values; a key
that is not a field is an error naming the key and the file. TOML has no null: ``range = "auto"``
is the automatic range, and a field left out keeps the value of the layer below. Each value's type
is checked as the layer is read; the combination of all layers is checked once, by BakeSettings
(ranges, flags that have no effect), and its error then says which files the settings came from.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from .errors import SettingsError
from .settings import BakeSettings, check_given, coerce_field

CONFIG_FILE = "cubebake.toml"
PYPROJECT = "pyproject.toml"
PYPROJECT_TABLE = "[tool.cubebake]"

FIELDS = tuple(f.name for f in dataclasses.fields(BakeSettings))


@dataclass(frozen=True)
class Layer:
    """One source of settings: ``source`` says where (a file and its table, or "command line"),
    ``path`` is the file (None for the command line), ``values`` the BakeSettings fields it sets."""

    source: str
    values: Mapping
    path: str | None = None


def settings_values(table: Mapping, where: str, path: str | os.PathLike | None, ignore: Sequence[str] = ()) -> dict:
    """The BakeSettings fields of a TOML table, each value checked for its type: SettingsError for
    a key that is no field (naming the key, the table ``where`` and the file ``path``) or a value of
    the wrong type. ``ignore``: keys that belong to the caller (a manifest asset's ``input``)."""
    inside = f" in {where}" if where else ""
    values = {}
    for key, value in table.items():
        if key in ignore:
            continue
        name = key.replace("-", "_")
        if name not in FIELDS:
            raise SettingsError(
                f"unknown key {key!r}{inside}",
                path=path,
                fix=f"use BakeSettings field names ({', '.join(FIELDS)})"
                + (f" or {', '.join(ignore)}" if ignore else ""),
            )
        if name in values:
            raise SettingsError(f"{name} is set twice{inside} ({key!r})", path=path, fix="keep one of them")
        if name == "range" and value == "auto":
            value = None
        try:
            values[name] = coerce_field(name, value)
        except SettingsError as err:
            raise SettingsError(f"{key}{inside}: {err.problem}", path=path, fix=err.fix) from None
    return values


def read_toml(path: str | os.PathLike) -> dict:
    """A TOML file as a dict; SettingsError naming the file when it cannot be read or parsed."""
    import tomllib

    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise SettingsError("file not found", path=path, fix="check the path") from None
    except OSError as err:
        raise SettingsError(f"cannot read the file ({err.strerror})", path=path, fix="check its permissions") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise SettingsError(f"not valid TOML ({err})", path=path, fix="fix the syntax (https://toml.io)") from None


def find_config(start: str | os.PathLike | None = None) -> pathlib.Path | None:
    """The config file for a run in folder ``start`` (default: the working folder): going upward,
    the first ``cubebake.toml``, or ``pyproject.toml`` with a ``[tool.cubebake]`` table. The search
    stops at the project root (the first folder with a ``pyproject.toml`` or ``.git``): a
    ``cubebake.toml`` beside a ``pyproject.toml`` wins over its table."""
    folder = pathlib.Path(os.getcwd() if start is None else start).absolute()
    for candidate in (folder, *folder.parents):
        own = candidate / CONFIG_FILE
        if own.is_file():
            return own
        project = candidate / PYPROJECT
        if project.is_file():
            return project if "cubebake" in read_toml(project).get("tool", {}) else None
        if (candidate / ".git").exists():
            return None
    return None


def read_config(path: str | os.PathLike) -> Layer:
    """The layer of a config file: a ``cubebake.toml`` (top-level keys), or any other ``.toml``
    named ``pyproject.toml`` (its ``[tool.cubebake]`` table, empty when absent)."""
    data = read_toml(path)
    if pathlib.Path(path).name == PYPROJECT:
        table = data.get("tool", {}).get("cubebake", {})
        source = f"{path} {PYPROJECT_TABLE}"
        if not isinstance(table, dict):
            raise SettingsError(f"{PYPROJECT_TABLE} is not a table", path=path, fix="write it as [tool.cubebake]")
    else:
        table, source = data, str(path)
    where = PYPROJECT_TABLE if pathlib.Path(path).name == PYPROJECT else ""
    return Layer(source, settings_values(table, where, path), os.fspath(path))


def config_layers(config: str | os.PathLike | None = None, start: str | os.PathLike | None = None) -> list[Layer]:
    """The config file's layer: ``config`` when given, else :func:`find_config` from ``start``;
    [] when there is none."""
    path = config if config is not None else find_config(start)
    return [] if path is None else [read_config(path)]


@dataclass(frozen=True)
class Resolved:
    """The settings of a stack of layers and, for each field, the source of its value ("default"
    when no layer set it)."""

    settings: BakeSettings
    sources: dict
    layers: tuple


def resolve(layers: Sequence[Layer], given: Sequence[str] = ()) -> Resolved:
    """Apply ``layers`` in order over the defaults. ``given``: the fields given on purpose (the
    command line's typed flags) for :func:`cubebake.settings.check_given`; a value from a file
    counts as given when it differs from the default (as from Python), so that a higher layer
    can undo a lower one's value by writing the default (``range = "auto"`` in an asset whose
    encoding takes no range, over a ``range = 4`` in ``[defaults]``). SettingsError names the
    files the settings came from."""
    values: dict = {}
    sources = dict.fromkeys(FIELDS, "default")
    for layer in layers:
        values.update(layer.values)
        sources.update(dict.fromkeys(layer.values, layer.source))
    try:
        settings = BakeSettings(**values)
        check_given(settings, given)
    except SettingsError as err:
        files = [layer.path for layer in layers if layer.path is not None]
        if not files:
            raise
        raise SettingsError(f"{err.problem} (settings from {', '.join(dict.fromkeys(files))})", fix=err.fix) from None
    return Resolved(settings, sources, tuple(layers))


def settings_from_config(
    overrides: Mapping | None = None,
    *,
    config: str | os.PathLike | None = None,
    start: str | os.PathLike | None = None,
) -> BakeSettings:
    """BakeSettings as the command line makes them: the defaults, then the config file (``config``,
    or the one :func:`find_config` finds from ``start``, default the working folder), then
    ``overrides`` (BakeSettings fields)."""
    layers = config_layers(config, start)
    if overrides:
        layers.append(Layer("overrides", settings_values(overrides, "overrides", None)))
    return resolve(layers).settings
