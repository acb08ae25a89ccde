"""The report's two tables of domain knowledge, read from the YAML files beside this module:

* ``report.yaml``: which stages make the verdict matrix and the summaries, and each verdict
  metric's thresholds;
* ``units.yaml``: the unit of every metric key.

Importing this module is cheap (pydantic + yaml); both files are read once per process.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError, model_validator

from runner.errors import StageError

HERE = Path(__file__).resolve().parent
REPORT_FILE = HERE / "report.yaml"
UNITS_FILE = HERE / "units.yaml"
TRAJECTORY = "trajectory"  # `stage:` value meaning the column's own trajectory stage

Status = Literal["good", "warn", "bad", "info"]


class Verdict(BaseModel):
    """One metric of a matrix cell (report.yaml says what each field means)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    group: Literal["kinematic", "physical"]
    label: str
    stage: str
    key: str
    where: dict[str, Any] = {}
    good: float | bool | None = None
    bad: float | bool | None = None
    higher: bool = False

    @model_validator(mode="after")
    def _thresholds(self) -> Verdict:
        flags = [v for v in (self.good, self.bad) if isinstance(v, bool)]
        if flags and len(flags) != sum(v is not None for v in (self.good, self.bad)):
            raise ValueError(f"{self.key}: give booleans or numbers as thresholds, not both")
        numbers = not flags and self.good is not None and self.bad is not None
        if numbers and (self.bad < self.good) != self.higher:
            raise ValueError(
                f"{self.key}: good {self.good} and bad {self.bad} are in the wrong order"
                f" for higher: {self.higher}"
            )
        return self

    def status(self, value: Any) -> Status:
        """good / warn / bad of one value; info when the verdict has no threshold."""
        if self.good is None and self.bad is None:
            return "info"
        if isinstance(self.good, bool) or isinstance(self.bad, bool):
            if not isinstance(value, bool):
                return "info"
            if self.good is not None:
                return "good" if value == self.good else "bad"
            return "bad" if value == self.bad else "good"
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return "info"
        sign = -1.0 if self.higher else 1.0
        v = sign * float(value)
        if self.bad is not None and v > sign * float(self.bad):
            return "bad"
        if self.good is not None and v > sign * float(self.good):
            return "warn"
        return "good"

    def rule(self) -> tuple[str, str]:
        """(good if, bad if) as text for the legend."""
        if isinstance(self.good, bool):
            return (f"= {str(self.good).lower()}", f"= {str(not self.good).lower()}")
        if isinstance(self.bad, bool):
            return (f"= {str(not self.bad).lower()}", f"= {str(self.bad).lower()}")
        lo, hi = ("≥", "<") if self.higher else ("≤", ">")
        good = "" if self.good is None else f"{lo} {self.good:g}"
        bad = "" if self.bad is None else f"{hi} {self.bad:g}"
        return (good, bad) if (good or bad) else ("shown, not judged", "")


class ReportConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    trajectory_stages: tuple[str, ...]
    segment_score_stages: tuple[str, ...] = ()
    synthesis_stages: tuple[str, ...] = ()
    verdicts: tuple[Verdict, ...]


class UnitTable(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    keys: dict[str, str]
    suffixes: dict[str, str]

    def unit(self, key: str) -> str | None:
        """The unit of a (possibly nested ``a.b``) metric key; None when unknown."""
        parts = key.split(".")
        for part in reversed(parts):
            found = self._one(part)
            if found is not None:
                return found
        return None

    def _one(self, name: str) -> str | None:
        if name in self.keys:
            return self.keys[name]
        best = max((s for s in self.suffixes if name.endswith(s)), key=len, default=None)
        return None if best is None else self.suffixes[best]


def _load(path: Path, model: type[BaseModel]) -> Any:
    try:
        return model.model_validate(yaml.safe_load(path.read_text()))
    except (OSError, yaml.YAMLError, ValidationError) as exc:
        first = str(exc).splitlines()
        raise StageError(f"{path}: {' '.join(first[:3])}") from None


@functools.cache
def report_config() -> ReportConfig:
    return _load(REPORT_FILE, ReportConfig)


@functools.cache
def unit_table() -> UnitTable:
    return _load(UNITS_FILE, UnitTable)
