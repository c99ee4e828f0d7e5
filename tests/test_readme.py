"""The README's printed figures are what the commands print (the fast ones here; `make check-readme` runs all)."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from check_readme import blocks, check, compare  # noqa: E402


def test_compare_reads_words_numbers_and_bounds():
    printed = ["static gain vs the full FE model (ports released): max relative difference 2.24e-06", "wrote x"]
    assert compare("static gain vs the full FE model (ports released): max relative difference < 1e-5", printed) == ""
    assert compare("static gain vs the full FE model (ports released): max relative difference 9.06e-08", printed)
    assert compare("static gain vs full FE: max relative difference 2.24e-06", printed)  # other words
    assert compare("first mode outside 0.5 %: mode 10", ["first mode outside 0.5 %: mode 10"]) == ""
    assert compare("first mode outside 0.5 %: mode 10", ["first mode outside 0.5 %: mode 9"])


def test_the_readme_rom_example_prints_what_the_readme_says(tmp_path):
    found = [(c, lines) for c, lines in blocks() if c.startswith("flexdesign rom ")]
    assert found, "the README's ROM example has lost its printed lines"
    for command, lines in found:
        assert check(command, lines, tmp_path) == []
