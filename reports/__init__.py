"""The PDF report (``ospnn report``): see :mod:`reports.build`."""

from reports.build import DEFAULT_OUT, build_report, main_report
from reports.inputs import AUTO

__all__ = ["AUTO", "DEFAULT_OUT", "build_report", "main_report"]
