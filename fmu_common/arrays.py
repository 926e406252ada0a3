"""An FMU interface as FMI 3.0 has it: the scalar vectors of `interface` grouped into arrays.

The interface modules declare FMI 2.0 scalars (`E.x`, `E.y`, `E.z`; `tracker.qw` ...
`tracker.qz`). For FMI 3.0 each run of consecutive variables of one kind, causality and unit
that are the axes or the quaternion components of one vector becomes one array variable:

| scalars | array | size |
| --- | --- | --- |
| `P.x`, `P.y`, `P.z` | `P` (`P.position` when `P.` also starts other names: `tracker.position`) | axes (3) |
| `P.w`, `P.x`, `P.y`, `P.z` | `P` (`q`) | quaternion (4) |
| `Pqw`, `Pqx`, `Pqy`, `Pqz` | `Pq` (`tracker.q`, `truth.q`) | quaternion (4) |

Everything else stays a scalar of the same name. The members keep their order, so element
i of an array is its i-th scalar; a new variable in an interface file appears here by itself.
The two sizes are the FMUs' structural parameters (`SIZES`).
"""
from __future__ import annotations

from dataclasses import dataclass

from .interface import AXES, QUATERNION, Variable

# structural parameter name -> (size, description)
SIZES: dict[str, tuple[int, str]] = {
    "axes": (3, "Number of spatial axes of a position array (x, y, z)"),
    "quaternion": (4, "Number of components of a quaternion array (w, x, y, z: scalar first)"),
}


@dataclass(frozen=True)
class Grouped:
    """One FMI 3.0 variable: a scalar (`size` None, one member) or an array of `members` (the
    interface's scalar names, in element order) whose length is the structural parameter `size`."""
    name: str
    kind: str
    causality: str
    description: str
    unit: str
    members: tuple[str, ...]
    starts: tuple
    size: str | None = None


def _vector(variables: tuple[Variable, ...], i: int) -> tuple[str, str, int] | None:
    """(array name, size name, length) if a vector starts at variables[i], else None."""
    for size, suffixes, separator in (("quaternion", QUATERNION, "."), ("quaternion", QUATERNION, "q"),
                                      ("axes", AXES, ".")):
        run = variables[i:i + len(suffixes)]
        if len(run) < len(suffixes):
            continue
        first = run[0].name
        head = first[:len(first) - 1] if first.endswith(separator + suffixes[0]) else None
        if head is None:
            continue
        if all(v.name == head + s and (v.kind, v.causality, v.unit) == (run[0].kind, run[0].causality, run[0].unit)
               and v.kind == "Real" for v, s in zip(run, suffixes)):
            name = head[:-1] if separator == "." else head  # "E." -> "E"; "tracker.q" stays
            return name, size, len(suffixes)
    return None


def _description(run: tuple[Variable, ...]) -> str:
    """The members' common text around what differs: "True displacement, [x ...; y ...; z ...]"."""
    texts = [v.description for v in run]
    prefix = texts[0][:len(_common(texts))]
    prefix = prefix[:prefix.rfind(" ") + 1]  # at a word boundary
    suffix = _common([t[len(prefix):][::-1] for t in texts])[::-1]
    cuts = [i for i in (suffix.find(", "), suffix.find(" ")) if i >= 0]
    suffix = suffix[min(cuts):] if cuts else ""
    middles = [t[len(prefix):len(t) - len(suffix)] for t in texts]
    return f"{prefix}[{'; '.join(middles)}]{suffix}"


def _common(texts: list[str]) -> str:
    """The longest common prefix of the texts."""
    first = texts[0]
    n = 0
    while n < len(first) and all(len(t) > n and t[n] == first[n] for t in texts):
        n += 1
    return first[:n]


def group(variables: tuple[Variable, ...]) -> tuple[Grouped, ...]:
    """The FMI 3.0 variables of an interface's inputs or outputs, in order."""
    grouped: list[Grouped] = []
    all_names = [v.name for v in variables]
    i = 0
    while i < len(variables):
        found = _vector(variables, i)
        if found is None:
            v = variables[i]
            grouped.append(Grouped(v.name, v.kind, v.causality, v.description, v.unit, (v.name,), (v.start,)))
            i += 1
            continue
        name, size, length = found
        run = variables[i:i + length]
        members = tuple(v.name for v in run)
        if any(n.startswith(name + ".") and n not in members for n in all_names):
            name += ".position"  # the prefix names other variables too: "tracker.valid"
        first = run[0]
        grouped.append(Grouped(name, first.kind, first.causality, _description(run), first.unit, members,
                               tuple(v.start for v in run), size))
        i += length
    return tuple(grouped)


def element_names(grouped: tuple[Grouped, ...]) -> dict[str, tuple[str, ...]]:
    """{FMI 3.0 name: the interface's scalar names of its elements}."""
    return {g.name: g.members for g in grouped}


__all__ = ["Grouped", "SIZES", "element_names", "group"]
