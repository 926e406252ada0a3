"""How much the chosen candidate's in vivo scores move when one default is halved or doubled.

Not a tuning: every variant is scored on the same frames as the benchmark (480-599), to show
how sharply the result depends on each default (a result that holds only at the defaults
would be one fitted to these frames).

    python -m research.nonperiodic.sensitivity
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from . import records, scoring
from .candidates import CHOSEN, by_name
from .replay import replay

VARIANTS = {
    "damping": "settings", "resonance": "settings", "harmonics_cardiac": "settings",
    "aperiodic_time_constant": "settings", "process_cardiac": "settings", "gate_outlier_range": "settings",
    "order": "direct", "memory": "direct", "blend_time": "direct",
}
DIRECT_DEFAULTS = {"order": 12, "memory": 60.0, "blend_time": 5.0}


def worst_ratios(settings, direct) -> list[float]:
    ratios = []
    for track in records.invivo():
        run = replay(track.z, track.dt, settings, direct=direct)
        s = scoring.score(track.z, run["predictions"], track.split)
        b = scoring.baselines(track.z, track.split)
        ratios.append([s[L] / b["AR(12)"][L] for L in scoring.LEADS])
    return np.max(ratios, axis=0).tolist()


def main() -> None:
    chosen = by_name(CHOSEN)
    print(f"{'variant':<34}" + "".join(f"{f'worst xAR L{L}':>14}" for L in scoring.LEADS))
    print(f"{'defaults':<34}" + "".join(f"{v:>14.3f}" for v in worst_ratios(chosen.settings, chosen.direct)))
    for name, where in VARIANTS.items():
        for factor in (0.5, 2.0):
            if where == "settings":
                value = getattr(chosen.settings, name) * factor
                value = int(round(value)) if isinstance(getattr(chosen.settings, name), int) else value
                settings, direct = replace(chosen.settings, **{name: value}), chosen.direct
            else:
                value = DIRECT_DEFAULTS[name] * factor
                value = int(round(value)) if name == "order" else value
                settings, direct = chosen.settings, {**chosen.direct, name: value}
            label = f"{name} = {value:g}"
            print(f"{label:<34}" + "".join(f"{v:>14.3f}" for v in worst_ratios(settings, direct)), flush=True)


if __name__ == "__main__":
    main()
