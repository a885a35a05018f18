"""`companion`: the command line of the companion process (its commands land with their issues)."""

from __future__ import annotations

import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    print("companion: no commands yet; the SITL is `sitl run` (see README.md)", file=sys.stderr)
    return 2 if args else 0
