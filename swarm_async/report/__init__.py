"""Report of a results folder: figures after the paper's and a markdown summary.

Only reads the folder (docs/results-format.md); writes ``RUN_DIR/report/``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .figures import FIGURES, SkipFigure, render_all
from .loader import ReportError, RunData, load_run
from .markdown import write_markdown

__all__ = ["FIGURES", "ReportError", "ReportResult", "RunData", "SkipFigure", "load_run",
           "write_report"]


@dataclass(frozen=True)
class ReportResult:
    """What :func:`write_report` wrote.

    ``figures`` maps figure name (e.g. ``"distances"``) to its PNG; ``skipped`` maps the
    figures not drawn to the reason; ``warnings`` lists what was missing or dropped.
    """

    report_dir: Path
    figures: dict[str, Path]
    markdown: Path
    warnings: list[str]
    skipped: dict[str, str] = field(default_factory=dict)


def write_report(run_dir: Path) -> ReportResult:
    """Read the results folder ``run_dir`` and write figures and ``report.md`` to
    ``run_dir/report/``. Raises :class:`ReportError` if it is not a results folder."""
    data = load_run(Path(run_dir))
    report_dir = data.run_dir / "report"
    figures, skipped, fig_warnings = render_all(data, report_dir)
    warnings = [*data.warnings, *fig_warnings]
    md = write_markdown(data, report_dir, figures, skipped, warnings)
    return ReportResult(report_dir=report_dir, figures=figures, markdown=md,
                        warnings=warnings, skipped=skipped)
