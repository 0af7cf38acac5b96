"""ospnn: operational-space neural-network adaptive motion control of robot manipulators.

The package is layered; each layer imports only the ones below it (checked by import-linter
in the test suite)::

    ospnn.cli        the ``ospnn`` command line
    ospnn.reports    the PDF report
    ospnn.analysis   property verification, Lyapunov bounds, linear analyses
    ospnn.sim        the compiled closed-loop simulation
    ospnn.codegen    CasADi-generated C for plant, controllers and estimators
    ospnn.symbolic   robot models on CasADi symbols, the problem definition
    ospnn.core       configuration, cache, progress, errors

Importing ``ospnn`` imports none of them and changes no global state.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ospnn")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"
