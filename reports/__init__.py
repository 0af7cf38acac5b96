"""The PDF report (``ospnn report``): see :mod:`ospnn.reports.build`."""

if __name__ != "ospnn.reports":  # the repository root on sys.path would load this folder twice
    raise ImportError(f"import ospnn.reports, not {__name__}: the folder reports/ installs as ospnn.reports")

from ospnn.reports.build import DEFAULT_OUT, build_report
from ospnn.reports.inputs import Unavailable

__all__ = ["DEFAULT_OUT", "Unavailable", "build_report"]
