"""Writing matplotlib figures the same way everywhere (PNG, 110 dpi, directories made)."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def save_figure(fig: Any, out: Path) -> Path:
    import matplotlib.pyplot as plt  # noqa: PLC0415 - callers chose the Agg backend first

    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
