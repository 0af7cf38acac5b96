"""Draw the front page's picture, docs/_static/fig1.png: the paper's Fig. 1 at the defaults.

Run from the repository with the project's environment (it simulates the three controllers on the
PUMA 560, as ``ospnn simulate`` does, a few seconds with a warm cache)::

    .venv/bin/python docs/_tools/front_figure.py

The README and the documentation's front page show the file; rerun this after a change that moves
the figure, and commit the PNG (about 60 kB).
"""

from pathlib import Path

from ospnn.core.config import load_config
from ospnn.sim.figures import error_figure
from ospnn.sim.tracking import run_tracking

OUT = Path(__file__).resolve().parent.parent / "_static" / "fig1.png"


def main() -> None:
    summary, runs = run_tracking(load_config())
    fig = error_figure(runs)  # the quick-look layout of ospnn simulate's fig1.png
    fig.savefig(OUT, dpi=72, metadata={"Software": None})
    print(f"wrote {OUT} ({OUT.stat().st_size / 1024:.0f} kB)")


if __name__ == "__main__":
    main()
