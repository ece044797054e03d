"""The benchmark's figures (a value, its unit, a target) and the report that prints them."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True)
class Target:
    op: str  # ">=" or "<="
    value: float

    def met(self, value: float) -> bool:
        return value >= self.value if self.op == ">=" else value <= self.value

    def __str__(self) -> str:
        return f"{self.op} {fmt(self.value)}"


@dataclass
class Figure:
    """One measured figure; ``met`` is None without a target, a value, or when not judged."""

    key: str
    label: str
    value: float | None
    unit: str
    target: Target | None = None
    runs: int = 1
    shortened: bool = False
    judged: bool = True  # False: the target does not apply to this (shortened) measurement
    note: str = ""

    @property
    def met(self) -> bool | None:
        if self.target is None or self.value is None or not self.judged:
            return None
        return bool(self.target.met(self.value))

    def to_json(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "value": finite_or_none(self.value),
            "unit": self.unit,
            "target": None if self.target is None else asdict(self.target),
            "met": self.met,
            "runs": self.runs,
            "shortened": self.shortened,
            "note": self.note,
        }


def finite_or_none(value: float | None) -> float | None:
    """``value`` as a float, None when missing, NaN or infinite (JSON has no NaN)."""
    if value is None or not math.isfinite(value):
        return None
    return float(value)


def fmt(value: float | None) -> str:
    """``value`` printed with a precision that fits its size; ``-`` for none."""
    if value is None or not math.isfinite(value):
        return "-"
    if abs(value) >= 1e7:
        return f"{value:.3g}"
    if abs(value) >= 100:
        return f"{value:,.0f}"
    if abs(value) >= 10:
        return f"{value:.1f}"
    return f"{value:.2f}" if abs(value) >= 0.01 or value == 0 else f"{value:.1e}"


class Report:
    """Collects the figures and prints each as it comes."""

    def __init__(self, quick: bool, out: Callable[[str], None] = print) -> None:
        self.quick = quick
        self.figures: dict[str, Figure] = {}
        self.missing: list[str] = []
        self.methods: dict[str, float] = {}  # time shares per wrapped method [%]
        self.notes: list[str] = []
        self._out = out

    def section(self, title: str) -> None:
        self._out(f"\n{title}")

    def line(self, text: str) -> None:
        self._out(f"  {text}")

    def add(self, figure: Figure) -> Figure:
        self.figures[figure.key] = figure
        label = figure.label + (" *" if figure.shortened else "")
        verdict = {True: "met", False: "NOT MET", None: ""}[figure.met]
        if figure.target is not None and figure.met is None:
            verdict = "not judged" if figure.value is not None else "no value"
        target = f"target {figure.target}" if figure.target is not None else ""
        text = f"  {label:<62} {fmt(figure.value):>12} {figure.unit:<10} {target:<16} {verdict}"
        if figure.note and len(figure.note) <= 40:
            text = f"{text.rstrip()}  ({figure.note})"
        self._out(text.rstrip())
        if figure.note and len(figure.note) > 40:
            self._out(f"      ({figure.note})")
        return figure
