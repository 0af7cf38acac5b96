"""The one base class of ospnn's expected errors.

Every error a user can fix (a bad configuration value, a URDF that cannot be loaded, a robot
without operational-space terms, an unreachable trajectory, an unusable output path, a missing
compiler, ...) derives from :class:`OspnnError`; each kind keeps its other bases (``ValueError``,
``RuntimeError``, ``KeyError``), so ``except ValueError`` still catches the ones it caught before.
The ``ospnn`` command line catches :class:`OspnnError` in one place, prints it as one line
``ospnn <command>: error: <message>`` and exits with status 2. Anything else escaping is a bug
in ospnn. A failed check or a diverged run is not an error: it is a result (exit status 1).

The kinds live next to what raises them:

=========================================  ==========================================
``ospnn.core.config.ConfigError``          a configuration key or value
``ospnn.symbolic.ModelError``              the robot description (URDF, frame, drives)
``ospnn.symbolic.ModelInputError``         a numeric input's shape or finiteness
``ospnn.symbolic.SingularPoseError``       a near-singular Jacobian at a requested pose
``ospnn.symbolic.model.OperationalSpaceError``  operational-space terms of a robot with nv != 6
``ospnn.symbolic.native.NativeBuildError`` building or running the native component
``ospnn.codegen.pipeline.CodegenError``    generating, compiling or loading C
``ospnn.sim.scenario.ScenarioError``       a trajectory that cannot be tracked
``ospnn.analysis.region.RegionError``      a verification region or its sampling
``ospnn.codegen.export.ExportError``       an export request (controller, estimator, output folder, ...)
:class:`OutputPathError`                   an output file or folder that cannot be used
:class:`WriteError`                        an output that cannot be written (no space, read-only, ...)
:class:`SizeError`                         a requested size above its limit (steps, rows, runs, bytes)
=========================================  ==========================================
"""

from __future__ import annotations


class OspnnError(Exception):
    """An expected error a user can fix; the CLI prints it as one line and exits with status 2.

    The message names the offending value and where it came from (a configuration key, a
    file, a command-line option).
    """


class OutputPathError(OspnnError, ValueError):
    """An output path cannot be used: a file where a folder is needed (or the reverse), a
    missing or unwritable folder. Raised before any long computation starts."""


class WriteError(OspnnError, OSError):
    """Writing an output failed in the operating system: no space left, a read-only file system,
    a folder that cannot be created, a name too long. The message names the path and the reason
    (:func:`ospnn.core.files.os_reason`); nothing half-written is left behind. An ``OSError`` too,
    so code that caught the OS's error still catches it."""


class SizeError(OspnnError, ValueError):
    """A requested size (a run's control steps or log rows, a sweep's runs, an input file's
    bytes) exceeds its limit (:mod:`ospnn.core.limits`): refused, with the number and the limit,
    before anything is allocated."""
