"""Fuzzing cubebake's readers: the seed corpus (``corpus``), the mutations (``mutators``), the
cases and what they must do (``cases``), and the coverage-guided harness (``fuzz_readers``).

``tests/test_fuzz.py`` runs a few thousand seeded cases in the suite; ``make fuzz`` runs the
atheris harness for as long as you give it. See docs/fuzzing.md.
"""
