"""Report: figures and thesis-vs-this-run tables, rendered to Markdown and HTML."""

from hmas.report.types import VERDICTS, Row, Section

__all__ = ["VERDICTS", "Row", "Section"]
