"""matplotlib, set up once for every figure: without a display (and outside Jupyter) the Agg backend."""
from __future__ import annotations

import os
import sys

import matplotlib

if not os.environ.get("DISPLAY") and "ipykernel" not in sys.modules:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def _save(fig, path):
    """Save ``fig`` as a PNG at ``path`` (folders made) if a path is given; return the figure."""
    if path is not None:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        fig.savefig(path, dpi=110, bbox_inches="tight")
    return fig


def close(fig) -> None:
    plt.close(fig)
