"""Findings of import and validation: errors, warnings and notes, each one line.

A finding names where (a file, ``file:line``, or a record such as
``annotations/train.json: annotations[3] (id 17)``), a short kind (for counting),
and the problem. Errors make a dataset unusable; warnings are fixed or tolerated
and counted by kind; notes record conversions (16-bit, grayscale, alpha).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, field
from typing import Literal

from detservo.errors import DetservoError

Severity = Literal["error", "warning", "note"]


@dataclass(frozen=True)
class Finding:
    severity: Severity
    kind: str
    where: str
    message: str

    def line(self) -> str:
        return f"{self.severity}: {self.where}: {self.message}"


@dataclass
class Report:
    """Findings plus counters; ``stats`` holds totals such as images and annotations."""

    findings: list[Finding] = field(default_factory=list)
    stats: dict[str, int] = field(default_factory=dict)
    skipped: list[Finding] = field(default_factory=list)

    def error(self, kind: str, where: object, message: str) -> Finding:
        return self._add("error", kind, where, message)

    def warning(self, kind: str, where: object, message: str) -> Finding:
        return self._add("warning", kind, where, message)

    def note(self, kind: str, where: object, message: str) -> Finding:
        return self._add("note", kind, where, message)

    def _add(self, severity: Severity, kind: str, where: object, message: str) -> Finding:
        f = Finding(severity, kind, str(where), message)
        self.findings.append(f)
        return f

    def extend(self, other: Report) -> None:
        self.findings.extend(other.findings)

    @property
    def errors(self) -> list[Finding]:
        return [f for f in self.findings if f.severity == "error"]

    @property
    def warnings(self) -> list[Finding]:
        return [f for f in self.findings if f.severity == "warning"]

    @property
    def ok(self) -> bool:
        return not self.errors

    def counts(self, severity: Severity) -> dict[str, int]:
        return dict(Counter(f.kind for f in self.findings if f.severity == severity))

    def to_json(self) -> dict:
        return {
            "ok": self.ok,
            "stats": self.stats,
            "errors": self.counts("error"),
            "warnings": self.counts("warning"),
            "notes": self.counts("note"),
            "findings": [asdict(f) for f in self.findings],
            "skipped": [asdict(f) for f in self.skipped],
        }


class DatasetInvalid(DetservoError):
    """Raised when a dataset (or an import source) has errors; carries the report."""

    def __init__(self, message: str, report: Report, where: object = None):
        super().__init__(message, where=where)
        self.report = report
