"""Manifests: many assets, each with its own settings, in one TOML file (docs/batches.md).

    [defaults]                  # any BakeSettings field, over the config file's; and `output`
    size = 256
    output = "{name}"           # the output sub-folder template (this is the default)

    [[asset]]
    input = "maps/sky.hdr"      # relative to the manifest's folder
    output = "{name}/{size}"    # relative to the output root; {name} and any BakeSettings field
    vary = { size = [128, 512] }  # one bake per combination of the listed values

    [[asset]]
    input = "maps/studio_{face}.exr"
    lobe = "blinn"

Planning (:func:`plan_manifest`) turns it into :class:`~cubebake.batch.BakeTask` s and refuses,
before anything bakes: unknown keys (named with the file and the asset), bad values, output
folders outside the output root (absolute, ``..``, or through a symbolic link that leads out) and
two assets that would write the same outputs.
"""

from __future__ import annotations

import itertools
import os
import string
from collections.abc import Sequence

from .batch import BakeTask, check_collisions, check_inside
from .config import FIELDS, Layer, read_toml, resolve, settings_values
from .errors import SettingsError

ASSET_KEYS = ("input", "output", "vary")
"""The keys of an ``[[asset]]`` that are not BakeSettings fields."""

DEFAULT_OUTPUT = "{name}"
"""The output sub-folder of an asset whose manifest gives none."""


def _template_fields(template: str, where: str, path: str) -> list[str]:
    try:
        names = [field for _, field, _, _ in string.Formatter().parse(template) if field is not None]
    except ValueError as err:
        raise SettingsError(
            f"{where}: output template {template!r}: {err}", path=path, fix="write {{ for a brace"
        ) from None
    allowed = ("name",) + FIELDS
    for name in names:
        if name not in allowed:
            raise SettingsError(
                f"{where}: output template {template!r} names {{{name}}}, which is not a field",
                path=path,
                fix="use {name} or a BakeSettings field such as {size} or {lobe}",
            )
    return names


def _output_folder(template: str, name: str, settings, where: str, path: str) -> str:
    _template_fields(template, where, path)
    values = {field: getattr(settings, field) for field in FIELDS}
    values = {k: "-".join(v) if isinstance(v, tuple) else ("auto" if v is None else v) for k, v in values.items()}
    return template.format(name=name, **values)


def _variations(vary, where: str, path: str) -> list[dict]:
    """Each combination of a ``vary`` table's values (field -> list), in the table's order."""
    if vary is None:
        return [{}]
    if not isinstance(vary, dict) or not vary:
        raise SettingsError(
            f"{where}: vary must be a table of lists", path=path, fix="write vary = { size = [128, 256] }"
        )
    for key, values in vary.items():
        if not isinstance(values, list) or not values:
            raise SettingsError(
                f"{where}: vary.{key} must be a non-empty list", path=path, fix=f"write vary.{key} = [a, b]"
            )
    keys = list(vary)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(vary[k] for k in keys))]


def plan_manifest(
    manifest: str | os.PathLike,
    output_root: str | os.PathLike,
    *,
    below: Sequence[Layer] = (),
    above: Sequence[Layer] = (),
    given: Sequence[str] = (),
    force: bool = False,
) -> list[BakeTask]:
    """The tasks of a manifest, every check done (module docstring); nothing is baked.

    below : layers under the manifest's (the config file's); above : layers over every asset's
        (the command line's flags); given : the flags typed on purpose (settings.check_given);
        force : bake even what is up to date.
    """
    path = os.fspath(manifest)
    data = read_toml(path)
    for key in data:
        if key not in ("defaults", "asset"):
            raise SettingsError(
                f"unknown top-level key {key!r} in the manifest", path=path, fix="use [defaults] and [[asset]] tables"
            )
    defaults = data.get("defaults", {})
    assets = data.get("asset", [])
    if not isinstance(defaults, dict):
        raise SettingsError("[defaults] is not a table", path=path, fix="write it as [defaults]")
    if not isinstance(assets, list) or not assets or not all(isinstance(a, dict) for a in assets):
        raise SettingsError("no [[asset]] tables", path=path, fix='add [[asset]] tables with input = "map.hdr"')
    default_output = defaults.get("output", DEFAULT_OUTPUT)
    layers = list(below) + [
        Layer(f"{path} [defaults]", settings_values(defaults, "[defaults]", path, ("output",)), path)
    ]
    folder = os.path.dirname(path)
    root = os.fspath(output_root)
    from .pipeline import output_name

    tasks = []
    for index, asset in enumerate(assets):
        where = f"[[asset]] {index + 1}"
        source = asset.get("input")
        if not isinstance(source, str) or not source:
            raise SettingsError(
                f"{where} has no input", path=path, fix='add input = "map.hdr" (relative to the manifest)'
            )
        where = f"{where} ({source})"
        own = settings_values(asset, where, path, ASSET_KEYS)
        template = asset.get("output", default_output)
        if not isinstance(template, str):
            raise SettingsError(f"{where}: output must be a string", path=path, fix='write output = "{name}/{size}"')
        input_path = os.path.normpath(os.path.join(folder, source))
        name = output_name(input_path)
        for variation in _variations(asset.get("vary"), where, path):
            varied = settings_values(variation, f"{where} vary", path)
            asset_layers = [*layers, Layer(f"{path} {where}", {**own, **varied}, path), *above]
            settings = resolve(asset_layers, given).settings
            sub = _output_folder(template, name, settings, where, path)
            check_inside(root, sub, f"{path}: {where}")
            output_dir = os.path.normpath(os.path.join(root, sub))
            tasks.append(BakeTask(input=input_path, output_dir=output_dir, name=name, settings=settings, force=force))
    try:
        check_collisions(tasks)
    except SettingsError as err:
        raise SettingsError(err.problem, path=path, fix=err.fix) from None
    return tasks
