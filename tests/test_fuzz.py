"""Seeded, bounded fuzzing of every reader (tests/fuzz, docs/fuzzing.md).

A tiny map is baked at test time in seven configurations (every encoding, DDS with DX10 and
legacy headers, KTX2, EXR cubes of half and float): the seed corpus. Mutations of those files and
of the sidecars beside them, blind and format-aware, must only ever give success or an InputError
(FormatError is one) with a one-line message naming a file, in bounded time.
"""

from __future__ import annotations

import pytest
from fuzz.cases import CASE_TIME_LIMIT, Case, check_file, run_many, write_case
from fuzz.corpus import bake_corpus, load_corpus

CASES = 6000
"""Mutated cases in the suite: about 8 s on two cores. More: python tests/fuzz/cases.py --cases 0:100000."""


@pytest.fixture(scope="module")
def corpus_folder(tmp_path_factory):
    return bake_corpus(tmp_path_factory.mktemp("fuzz-corpus"))


def test_the_seed_corpus_reads_cleanly(corpus_folder, tmp_path):
    """Every file as baked: every reader succeeds, except load_envmap, which refuses KTX2 files
    and the DDS files whose sidecar says they hold scaled values or the MIP level."""
    corpus = load_corpus(corpus_folder)
    assert {seed.kind for seed in corpus.seeds} == {"dds", "ktx2", "exr"} and len(corpus.seeds) > 30
    for seed in corpus.seeds:
        sidecar = corpus.sidecars[seed.label]
        path = write_case(Case(0, seed.kind, seed.label, seed.name, seed.data, sidecar, ()), tmp_path)
        failures, outcomes = check_file(path, seed.kind, with_cli=True, time_limit=CASE_TIME_LIMIT)
        assert not failures, failures
        refused = seed.kind == "ktx2" or (
            seed.kind == "dds" and (seed.label not in ("float", "float32", "rgb9e5") or "miplevel" in seed.name)
        )
        for reader, outcome in outcomes:
            want = "InputError" if reader == "load_envmap" and refused else "ok"
            assert outcome == want, (seed.label, seed.name, reader, outcome)


@pytest.mark.slow
def test_mutated_files_give_only_cubebake_errors(corpus_folder, tmp_path):
    report = run_many(corpus_folder, tmp_path, 0, CASES, processes=2, timeout=300)
    shown = "\n\n".join(report["failures"][:8])
    assert not report["failures"], (
        f"{len(report['failures'])} failures; reproduce one with python tests/fuzz/cases.py --show N\n{shown}"
    )
    assert report["cases"] == CASES and min(report["by_kind"].values()) > CASES // 5
    outcomes = report["outcomes"]
    # the mutations reach both sides: many files are refused, and many still read
    assert outcomes["FormatError"] > 3 * CASES // 2 and outcomes["ok"] > CASES // 2, outcomes
    assert report["slowest"][0] < CASE_TIME_LIMIT / 2, report["slowest"]


def test_the_atheris_harness_runs_its_seeds(corpus_folder, monkeypatch):
    """The coverage-guided harness (make fuzz) on framed seeds, without atheris; it raises when
    a reader misbehaves."""
    from fuzz import cases, fuzz_readers

    corpus = load_corpus(corpus_folder)
    for seed in corpus.seeds[::4]:
        fuzz_readers.one_input(fuzz_readers.frame(seed.data, corpus.sidecars[seed.label]))
        fuzz_readers.one_input(fuzz_readers.frame(seed.data[:100], None))
    fuzz_readers.one_input(b"")

    def broken_reader(path):
        raise KeyError("a reader's bug")

    monkeypatch.setattr(cases, "readers", lambda kind: [("broken", broken_reader)])
    with pytest.raises(AssertionError, match="broken: KeyError"):
        fuzz_readers.one_input(fuzz_readers.frame(corpus.seeds[0].data, None))
