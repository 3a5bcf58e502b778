"""cubebake: offline cubemap prefilter and asset bake.

The public API is imported lazily, so that ``import cubebake`` (and ``cubebake --help``) stays
fast and loads numba and OpenImageIO only when a step needs them.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> module that defines it
_API = {
    "BakeSettings": "cubebake.settings",
    "CubebakeError": "cubebake.errors",
    "InputError": "cubebake.errors",
    "SettingsError": "cubebake.errors",
    "FormatError": "cubebake.errors",
    "OutputError": "cubebake.errors",
    "MemoryLimitError": "cubebake.errors",
    "CubebakeWarning": "cubebake.errors",
    "EncodingLossWarning": "cubebake.pipeline",
    "estimate_memory": "cubebake.memory",
    "read_image": "cubebake.io.read",
    "Image": "cubebake.io.read",
    "load_envmap": "cubebake.layouts",
    "EnvMap": "cubebake.layouts",
    "assemble": "cubebake.layouts",
    "detect_layout": "cubebake.layouts",
    "to_cube": "cubebake.resample",
    "cube_to_latlong": "cubebake.resample",
    "write_exr": "cubebake.io.exr",
    "write_exr_cube": "cubebake.outputs",
    "read_exr_cube": "cubebake.io.exr",
    "convert": "cubebake.convert",
    "bake": "cubebake.pipeline",
    "BakeResult": "cubebake.pipeline",
    "prefilter_chain": "cubebake.prefilter",
    "specular_powers": "cubebake.lobes",
    "level_exponents": "cubebake.lobes",
    "ggx_roughness": "cubebake.lobes",
    "level_of_ggx_roughness": "cubebake.lobes",
    "prefilter_mixture_chain": "cubebake.prefilter",
    "project_sh": "cubebake.sh",
    "irradiance_sh": "cubebake.sh",
    "eval_sh": "cubebake.sh",
    "irradiance_matrices": "cubebake.sh",
    "irradiance_cube": "cubebake.sh",
    "min_irradiance": "cubebake.sh",
    "encode_level": "cubebake.encode",
    "decode_level": "cubebake.encode",
    "choose_range": "cubebake.encode",
    "write_dds": "cubebake.io.dds",
    "read_dds": "cubebake.io.dds",
    "write_ktx2": "cubebake.io.ktx2",
    "read_ktx2": "cubebake.io.ktx2",
    "inspect_file": "cubebake.inspect",
    "emit_shader": "cubebake.shader",
    "envbrdf_table": "cubebake.envbrdf",
    "write_envbrdf": "cubebake.envbrdf",
    "split_sum": "cubebake.envbrdf",
    "EnvBrdfSettings": "cubebake.envbrdf",
    "prefer_wide_vectors": "cubebake.kernels",
    "warm_up": "cubebake.warmup",
    "bake_many": "cubebake.batch",
    "settings_from_config": "cubebake.config",
    "BakeTask": "cubebake.batch",
    "AssetResult": "cubebake.batch",
    "run_task": "cubebake.batch",
}

__all__ = sorted(_API) + ["__version__"]


def __getattr__(name: str):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'cubebake' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
