"""The report of a batch (``--report FILE``): one JSON document, deterministic but for ``timings``.

    {
      "cubebake": "0.1.0",
      "summary": {"baked": 2, "failed": 1, "skipped": 0, "total": 3},
      "assets": [                      # in the order of the inputs (or the manifest's assets)
        {"id": "out/sky/sky", "input": "sky.hdr", "input_files": ["sky.hdr"],
         "name": "sky", "output_dir": "out/sky", "status": "baked", "error": null, "exit_code": 0,
         "outputs": [{"path": "out/sky/sky.exr", "sha256": "..."}, ..., {"path": "out/sky/sky.json", ...}],
         "warnings": []},
        ...
      ],
      "timings": {"out/sky/sky": {"read": 0.01, ..., "total": 0.21}, ...}
    }

Everything but ``timings`` is the same bytes for the same inputs, settings and outputs (paths as
the run spells them: run it from the same folder); timings are wall seconds per stage
(pipeline.STAGES, ``check`` for the up-to-date check, ``total``). Keys sorted, no timestamps.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence

from . import __version__
from .batch import STATUSES
from .io.atomic import write_bytes_atomic


def asset_id(result) -> str:
    """The key of an asset in the report: ``<output_dir>/<name>`` (unique in a batch)."""
    return os.path.join(result.output_dir, result.name)


def report_document(results: Sequence) -> dict:
    """The report of ``results`` (batch.AssetResult, in task order)."""
    summary = {status: sum(r.status == status for r in results) for status in STATUSES}
    summary["total"] = len(results)
    assets = [
        {
            "id": asset_id(r),
            "input": r.input,
            "input_files": list(r.input_files),
            "name": r.name,
            "output_dir": r.output_dir,
            "status": r.status,
            "error": r.error,
            "exit_code": r.exit_code,
            "outputs": [{"path": path, "sha256": sha} for path, sha in r.outputs],
            "warnings": list(r.warnings),
        }
        for r in results
    ]
    timings = {asset_id(r): {stage: round(s, 6) for stage, s in sorted(r.timings.items())} for r in results}
    return {"cubebake": __version__, "summary": summary, "assets": assets, "timings": timings}


def write_report(path: str | os.PathLike, results: Sequence) -> None:
    """Write the report of ``results`` to ``path`` atomically (sorted keys, two-space indent)."""
    text = json.dumps(report_document(results), indent=2, sort_keys=True) + "\n"
    write_bytes_atomic(path, text.encode("utf-8"))
