"""A suite run's results as JUnit XML (what CI servers read), one JSON object, or text."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from hstv_hil.verify.acceptance.runner import CaseResult


@dataclass(frozen=True)
class SuiteRun:
    suite: str
    link: str
    vehicle: str
    controller: str
    results: list[CaseResult]

    @property
    def counts(self) -> Counter[str]:
        return Counter(r.verdict for r in self.results)

    @property
    def passed(self) -> bool:
        c = self.counts
        return not c["fail"] and not c["error"] and bool(c["pass"])

    def wall_s(self) -> float:
        return math.fsum(r.wall_s for r in self.results)

    def summary_line(self) -> str:
        c = self.counts
        return (
            f"{self.suite} on {self.link} ({self.vehicle}, controller {self.controller}): "
            f"{len(self.results)} cases, {c['pass']} passed, {c['fail']} failed, "
            f"{c['error']} errors, {c['skip']} skipped ({self.wall_s():.1f} s)"
            f" - {'PASS' if self.passed else 'FAIL'}"
        )

    def to_json(self) -> dict[str, object]:
        c = self.counts
        return {
            "suite": self.suite,
            "link": self.link,
            "vehicle": self.vehicle,
            "controller": self.controller,
            "cases": len(self.results),
            "passed": c["pass"],
            "failed": c["fail"],
            "errors": c["error"],
            "skipped": c["skip"],
            "verdict": "PASS" if self.passed else "FAIL",
            "wall_s": round(self.wall_s(), 2),
            "results": [r.to_json() for r in self.results],
        }

    def write_junit(self, path: Path) -> None:
        """One <testsuite> of one <testcase> per case: <failure>, <error> or <skipped> with
        the message (every failed expectation in the body)."""
        c = self.counts
        suites = ET.Element("testsuites", name=self.suite)
        suite = ET.SubElement(
            suites,
            "testsuite",
            name=f"{self.suite}.{self.link}",
            tests=str(len(self.results)),
            failures=str(c["fail"]),
            errors=str(c["error"]),
            skipped=str(c["skip"]),
            time=f"{self.wall_s():.3f}",
        )
        props = ET.SubElement(suite, "properties")
        for key in ("link", "vehicle", "controller"):
            ET.SubElement(props, "property", name=key, value=getattr(self, key))
        for r in self.results:
            case = ET.SubElement(
                suite,
                "testcase",
                classname=f"{self.suite}.{self.link}",
                name=r.name,
                time=f"{r.wall_s:.3f}",
            )
            tag = {"fail": "failure", "error": "error", "skip": "skipped"}.get(r.verdict)
            if tag is not None:
                node = ET.SubElement(case, tag, message=r.message)
                node.text = "\n".join([*r.failures, r.link_line()]).strip() or r.message
        path.parent.mkdir(parents=True, exist_ok=True)
        ET.ElementTree(suites).write(path, encoding="utf-8", xml_declaration=True)


def result_line(r: CaseResult) -> str:
    head = f"  {r.verdict.upper():5s} {r.name}"
    if r.verdict == "pass":
        return f"{head} ({r.simulated_s:.1f} s simulated, {r.wall_s:.1f} s)"
    lines = [f"{head}: {r.message}"] + [f"        {m}" for m in r.failures[1:]]
    if r.verdict == "fail" and r.link:
        lines.append(f"        {r.link_line()}")
    return "\n".join(lines)
