"""Coverage-guided fuzzing of cubebake's readers with atheris (libFuzzer for Python): ``make fuzz``.

    make fuzz                                   # 30 minutes; FUZZ_SECONDS=7200 make fuzz for longer
    .venv/bin/python tests/fuzz/fuzz_readers.py --make-corpus .fuzz/corpus
    .venv/bin/python tests/fuzz/fuzz_readers.py .fuzz/corpus -max_total_time=600 -artifact_prefix=.fuzz/crashes/
    .venv/bin/python tests/fuzz/fuzz_readers.py .fuzz/crashes/crash-...   # run one saved input again

One input is a file and, optionally, the sidecar beside it:

    [n: 4 bytes, little-endian][n bytes: the file][the rest: tiny.json, when not empty]

The file is written as ``tiny.<dds|ktx2|exr|bin>`` (by its first bytes) and every reader that
applies runs on it, as in the suite's fuzz cases (:func:`fuzz.cases.check_file`): a reader may
return or raise an InputError with a one-line message naming a file, nothing else. Anything else
is raised out of the harness, and atheris saves the input as ``crash-<sha1>`` in
``-artifact_prefix``. Coverage comes from cubebake's Python code (instrumented on import);
OpenImageIO's C++ is not instrumented, so EXR inputs mostly explore cubebake's side.

Mutations: half are libFuzzer's own on the whole input (``atheris.Mutate``), half are the
format-aware ones of :mod:`fuzz.mutators` on the file or the sidecar, the frame kept.
"""

from __future__ import annotations

import pathlib
import random
import struct
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from fuzz import mutators  # noqa: E402
from fuzz.corpus import SIDECAR, bake_corpus, load_corpus  # noqa: E402

FOLDER = pathlib.Path(tempfile.mkdtemp(prefix="cubebake-fuzz-"))


def frame(data: bytes, sidecar: bytes | None) -> bytes:
    return struct.pack("<I", len(data)) + data + (sidecar or b"")


def unframe(blob: bytes) -> tuple[bytes, bytes | None]:
    if len(blob) < 4:
        return blob, None
    n = min(struct.unpack_from("<I", blob)[0], len(blob) - 4)
    return blob[4 : 4 + n], blob[4 + n :] or None


def kind_of(data: bytes) -> str | None:
    from cubebake.io.texture import container_of

    return container_of(data[:12])


def one_input(blob: bytes) -> None:
    """Run the readers on one framed input; AssertionError with what went wrong when one misbehaves."""
    from fuzz.cases import check_file

    data, sidecar = unframe(blob)
    kind = kind_of(data)
    for old in FOLDER.iterdir():
        old.unlink()
    path = FOLDER / f"tiny.{kind or 'bin'}"
    path.write_bytes(data)
    if sidecar is not None:
        (FOLDER / SIDECAR).write_bytes(sidecar)
    failures, _ = check_file(path, kind, with_cli=False)
    if failures:
        raise AssertionError("\n".join(failures))


def custom_mutator(blob: bytes, max_size: int, seed: int) -> bytes:
    import atheris

    rng = random.Random(seed)
    if rng.random() < 0.5:
        return atheris.Mutate(blob, max_size)
    data, sidecar = unframe(blob)
    kind = kind_of(data)
    if sidecar is not None and rng.random() < 0.3:
        sidecar, _ = mutators.json_mutation(rng, sidecar)
    elif kind is not None:
        data, _ = mutators.structured(rng, kind, data)
    else:
        data, _ = mutators.binary(rng, data)
    return frame(data, sidecar)[:max_size]


def make_corpus(folder: pathlib.Path) -> None:
    """Framed seeds from a bake of the tiny map: every file, with the sidecar beside DDS and EXR."""
    folder.mkdir(parents=True, exist_ok=True)
    bakes = folder.parent / "seed-bakes"
    if not (bakes / "float").is_dir():
        bake_corpus(bakes)
    corpus = load_corpus(bakes)
    for seed in corpus.seeds:
        sidecar = corpus.sidecars[seed.label] if seed.kind in ("dds", "exr") else None
        (folder / f"{seed.label}-{seed.name}").write_bytes(frame(seed.data, sidecar))
        (folder / f"{seed.label}-{seed.name}-alone").write_bytes(frame(seed.data, None))
    print(f"{2 * len(corpus.seeds)} seeds in {folder}")


def main() -> None:
    if len(sys.argv) == 3 and sys.argv[1] == "--make-corpus":
        make_corpus(pathlib.Path(sys.argv[2]))
        return
    import atheris

    with atheris.instrument_imports(include=["cubebake"]):
        import cubebake.inspect  # noqa: F401
        import cubebake.io.dds  # noqa: F401
        import cubebake.io.exr  # noqa: F401
        import cubebake.io.ktx2  # noqa: F401
        import cubebake.io.metadata  # noqa: F401
        import cubebake.io.read  # noqa: F401
        import cubebake.io.sidecar  # noqa: F401
        import cubebake.io.texture  # noqa: F401
        import cubebake.layouts  # noqa: F401
    import warnings

    warnings.simplefilter("ignore")  # repaired texels and numpy overflow are not failures
    atheris.Setup(sys.argv, one_input, custom_mutator=custom_mutator)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
