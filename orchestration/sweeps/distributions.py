"""The distribution grammar of a sweep's variations, and the draws.

    uniform(a,b)  normal(mean,std)  loguniform(a,b)  randint(a,b) (both ends included)
    choice(v1,v2,...)  or a constant: a number, true or false
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass

import numpy as np

from .errors import SweepError

_CALL = re.compile(r"^\s*(?P<kind>[a-z]+)\s*\((?P<args>.*)\)\s*$", re.S)


@dataclass(frozen=True)
class Distribution:
    """One distribution as written (`text`) and parsed: kind and arguments."""
    kind: str
    args: tuple
    text: str

    def draw(self, rng: np.random.Generator) -> object:
        a = self.args
        if self.kind == "constant":
            return a[0]
        if self.kind == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.kind == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(a[0]), math.log(a[1]))))
        if self.kind == "randint":
            return int(rng.integers(a[0], a[1], endpoint=True))
        return a[int(rng.integers(len(a)))]  # choice

    def kinds(self) -> set[str]:
        """The FMI types whose variables can take every value drawn."""
        if self.kind in ("uniform", "normal", "loguniform"):
            return {"Real"}
        values = self.args
        if all(isinstance(v, bool) for v in values):
            return {"Boolean"}
        if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
            return {"Real", "Integer"}
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            return {"Real"}
        return set()


def parse_distribution(text: str, where: str = "") -> Distribution:
    """`uniform(a,b)`, `normal(mean,std)`, `loguniform(a,b)`, `randint(a,b)` (both ends
    included), `choice(v1,v2,...)` or a constant (a number, true or false)."""
    where = where or text
    match = _CALL.match(text)
    if match is None:
        value = _toml_values(text, where, "a constant")
        if len(value) != 1:
            raise SweepError(f"{where}: expected a number, true/false or DIST(ARGS), got '{text}'")
        return Distribution("constant", tuple(value), text.strip())
    kind, args = match["kind"], tuple(_toml_values(match["args"], where, f"the arguments of {match['kind']}"))
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in args)
    if kind in ("uniform", "normal", "loguniform", "randint"):
        if len(args) != 2 or not numbers:
            raise SweepError(f"{where}: {kind} takes two numbers, got '{match['args'].strip()}'")
        a, b = args
        if kind == "uniform" and not a < b:
            raise SweepError(f"{where}: uniform(a,b) needs a < b")
        if kind == "normal" and not b >= 0:
            raise SweepError(f"{where}: normal(mean,std) needs std >= 0")
        if kind == "loguniform" and not 0 < a < b:
            raise SweepError(f"{where}: loguniform(a,b) needs 0 < a < b")
        if kind == "randint" and not (isinstance(a, int) and isinstance(b, int) and a <= b):
            raise SweepError(f"{where}: randint(a,b) needs integers a <= b")
        return Distribution(kind, (a, b), text.strip())
    if kind == "choice":
        if not args:
            raise SweepError(f"{where}: choice needs at least one value")
        if not (numbers or all(isinstance(v, bool) for v in args)):
            raise SweepError(f"{where}: choice takes numbers or true/false, got '{match['args'].strip()}'")
        return Distribution(kind, args, text.strip())
    raise SweepError(f"{where}: unknown distribution '{kind}' (known: uniform, normal, loguniform, randint, choice)")


def _toml_values(text: str, where: str, what: str) -> list:
    try:
        values = tomllib.loads(f"v = [{text}]")["v"]
    except tomllib.TOMLDecodeError:
        values = None
    if values is None or not all(isinstance(v, (int, float, bool)) for v in values):
        raise SweepError(f"{where}: {what} must be numbers or true/false, got '{text.strip()}'")
    return values


