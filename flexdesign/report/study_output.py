"""What a finished study writes and prints, by its kind: one entry per study kind (a sweep, sample or
optimisation; a comparison of designs) instead of a test of the result's attributes."""

from __future__ import annotations

from pathlib import Path

from ..inputs.study import ComparisonSpec, StudySpec
from .compare_report import comparison_lines, write_comparison_reports
from .study_report import study_lines, write_csv, write_reports


def _write_study(spec, result, out: Path, seconds: float):
    write_csv(result.rows, out / "results.csv")
    write_reports(spec, result, out, seconds)


# study kind -> (write its results.csv and reports, the lines `flexdesign study` prints)
KINDS = {StudySpec: (_write_study, study_lines), ComparisonSpec: (write_comparison_reports, comparison_lines)}


def write(spec, result, out: Path, seconds: float) -> list[str]:
    """Write the study's results.csv and reports into ``out``; return what ``flexdesign study`` prints."""
    write_files, lines = KINDS[type(spec)]
    write_files(spec, result, out, seconds)
    return lines(spec, result, out)
