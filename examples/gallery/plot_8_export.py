"""
Export a controller to C and replay it
======================================

``ospnn export`` writes a controller and its velocity estimator as a standalone C99 package: the
same CasADi Functions as the simulation loop, a context struct holding every byte (no allocation),
the configuration's parameters, a Makefile and a replay of the compiled loop's own run that
``make check`` compares exactly. :func:`ospnn.sim.export.export_package` is the library's entry
to it; here PD + gravity with the ideal (true) velocity, then ``make check`` in the package.
"""

# %%
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ospnn.codegen.export import ExportSpec
from ospnn.core.config import load_config
from ospnn.sim.export import export_package

TINY = os.environ.get("OSPNN_EXAMPLE_SIZE") == "tiny"

out = Path(tempfile.mkdtemp(prefix="ospnn-export-")) / "pdg-pkg"
result = export_package(load_config(), ExportSpec(controller="pdg", estimator="ideal"), out,
                        seconds=0.5 if TINY else 2.0)
print(f"{result.folder}: {result.samples} samples to replay, tolerance {result.check_rtol:g}")
for name in result.files:
    print("  ", name)

# %%
# Build it and replay the loop's run
# ----------------------------------
# A C99 compiler and libm are all it needs.
if shutil.which("make") and shutil.which("cc"):
    build = subprocess.run(["make", "-s", "check"], cwd=result.folder, capture_output=True, text=True)
    print(build.stdout.strip().splitlines()[-1] if build.stdout.strip() else build.stderr)
    build.check_returncode()

# %%
# The torques the exported step must reproduce, from the compiled loop's run
# --------------------------------------------------------------------------
expected = np.genfromtxt(result.folder / "example" / "expected.csv", delimiter=",", names=True)
torques = [n for n in expected.dtype.names if n.startswith("tau")]
fig, ax = plt.subplots(figsize=(6.5, 3.2))
for name in torques:
    ax.plot(expected[expected.dtype.names[0]], expected[name], lw=0.9, label=name)
ax.set_xlabel("t (s)")
ax.set_ylabel("joint torque (N m)")
ax.set_title("expected.csv: PD + gravity on the PUMA 560, replayed bit for bit by make check")
ax.legend(fontsize=7, ncol=3)
fig.tight_layout()
plt.show()
