"""Progress bars (tqdm) on stderr, shown only on a terminal."""
from __future__ import annotations

import sys

from tqdm import tqdm


def progress_bar(label: str, total: float, unit: str, show: bool = True, initial: float = 0) -> tqdm:
    """A bar over `total` units; hidden when `show` is false or stderr is not a terminal."""
    return tqdm(total=total, initial=initial, desc=label, unit=unit, leave=False, file=sys.stderr,
                disable=not (show and sys.stderr.isatty()),
                bar_format="{desc} {bar} {percentage:3.0f}% {elapsed}<{remaining}")
