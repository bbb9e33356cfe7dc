"""Claims: what a document states, what a run measured, and a verdict by a rule fixed in advance.

Every reproduction reports its findings as :class:`Claim` objects and every report and the
command line show them through one table (:func:`claims_markdown`, :func:`write_claims`).

A claim carries

- the document's statement (``document``) and the claim's short form (``statement``,
  ``"D > G"``), with ``labels`` saying where it was measured (``{"preset": "random"}``);
- the statistic that was estimated, the estimate and its bootstrap interval;
- the :class:`Rule` that decides it — written in code before the run, never chosen after
  seeing the numbers — and the verdict it gives: ``holds``, ``does not hold``,
  ``uninformative`` (the numbers cannot speak to the claim, e.g. fewer than two seeds or an
  untrained team) or ``not run`` (this size does not measure it);
- the seeds: their number and the per-seed values the interval was built from;
- its kind: ``reproduction`` (a finding of the document that could have come out either way)
  or ``sanity check`` (an identity that holds by construction, e.g. F(D) = 1 under open-loop
  perturbations), so that a table of "holds" is not padded with identities.

Seeds are the independent unit: every interval resamples training seeds (or whatever the
caller passes as its independent units), never the episodes or states within a seed.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, cast, get_args

import numpy as np

from spacemarl.analysis.stats import (
    Statistic,
    bootstrap_ci,
    iqm,
    paired_difference,
    relative_improvement,
)
from spacemarl.storage import write_json_atomic, write_text_atomic

Verdict = Literal["holds", "does not hold", "uninformative", "not run"]
Kind = Literal["reproduction", "sanity check"]
RuleTest = Literal["above", "below", "contains"]
VERDICTS: tuple[Verdict, ...] = get_args(Verdict)
KINDS: tuple[Kind, ...] = get_args(Kind)
RULE_TESTS: tuple[RuleTest, ...] = get_args(RuleTest)
CLAIMS_FORMAT = "spacemarl.claims/1"
MIN_SEEDS = 2  # an interval over fewer independent seeds says nothing about seed-to-seed spread


@dataclass(frozen=True)
class Rule:
    """Where the interval of a claim's estimate must lie for the claim to hold.

    Attributes:
        test: ``"above"`` — the whole interval above ``threshold`` (``low > threshold``);
            ``"below"`` — the whole interval below it (``high < threshold``);
            ``"contains"`` — the interval contains it (``low ≤ threshold ≤ high``: no
            detectable difference, for "X is flat" or "X = 1").
        threshold: the value the interval is compared with (finite).
    """

    test: RuleTest
    threshold: float = 0.0

    def __post_init__(self) -> None:
        if self.test not in RULE_TESTS:
            raise ValueError(f"Rule.test = {self.test!r} is not allowed; expected {RULE_TESTS}")
        if isinstance(self.threshold, bool) or not math.isfinite(float(self.threshold)):
            raise ValueError(f"Rule.threshold = {self.threshold!r} must be a finite number")
        object.__setattr__(self, "threshold", float(self.threshold))

    @classmethod
    def above(cls, threshold: float = 0.0) -> Rule:
        """Holds when the interval lies above ``threshold``."""
        return cls("above", threshold)

    @classmethod
    def below(cls, threshold: float) -> Rule:
        """Holds when the interval lies below ``threshold``."""
        return cls("below", threshold)

    @classmethod
    def contains(cls, threshold: float = 0.0) -> Rule:
        """Holds when the interval contains ``threshold``."""
        return cls("contains", threshold)

    def decide(self, low: float, high: float) -> bool:
        """Whether the interval ``[low, high]`` satisfies the rule."""
        if self.test == "above":
            return low > self.threshold
        if self.test == "below":
            return high < self.threshold
        return low <= self.threshold <= high

    def describe(self, confidence: float = 0.95) -> str:
        """``"95 % CI above 0"``, ``"95 % CI contains 1"``."""
        return f"{100 * confidence:g} % CI {self.test} {self.threshold:g}"

    def to_json(self) -> dict[str, Any]:
        """``{"test": …, "threshold": …}``."""
        return {"test": self.test, "threshold": self.threshold}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Rule:
        """Inverse of :meth:`to_json`."""
        return cls(cast(RuleTest, data["test"]), float(data["threshold"]))


@dataclass(frozen=True)
class Claim:
    """One claim of a document against what a run measured.

    Build claims with :meth:`paired`, :meth:`level`, :meth:`from_interval` or
    :meth:`not_run`; the verdict then follows from the rule (the constructor refuses a verdict
    that contradicts it).

    Attributes:
        statement: the claim's short form (``"D > G"``), unique within ``labels``.
        document: what the document reports (``"D > T(G) at full observability (Fig. 11)"``).
        statistic: what was estimated and how the interval was made.
        estimate: the point estimate (None when not run).
        ci_low, ci_high: its interval (None when not run).
        rule: the decision rule, fixed in code before the run.
        verdict: one of :data:`VERDICTS`.
        n_seeds: independent seeds (or other independent units) behind the interval.
        per_seed: the values the interval resampled, in seed order (differences for a paired
            claim, levels for a level claim).
        kind: ``"reproduction"`` or ``"sanity check"`` (holds by construction).
        labels: where the claim was measured (``{"preset": "random", "learner": "ccea"}``);
            the table shows each label as a column.
        compared: the IQM of each side of a difference ``(a, b)``, or None.
        relative_pct: ``100 · (mean a − mean b) / |mean b|`` of a difference, or None.
        confidence: coverage of the interval.
        note: why a claim is uninformative or not run (empty otherwise).
        asserted: a claim test asserts this claim holds at the quick size (chosen before that
            test first ran); False: reported only.
    """

    statement: str
    document: str
    statistic: str
    estimate: float | None
    ci_low: float | None
    ci_high: float | None
    rule: Rule
    verdict: Verdict
    n_seeds: int
    per_seed: tuple[float, ...] = ()
    kind: Kind = "reproduction"
    labels: Mapping[str, str] = field(default_factory=dict)
    compared: tuple[float, float] | None = None
    relative_pct: float | None = None
    confidence: float = 0.95
    note: str = ""
    asserted: bool = False

    def __post_init__(self) -> None:
        where = f"Claim {self.statement!r}"
        if not self.statement or not self.document:
            raise ValueError(f"{where}: statement and document must be non-empty")
        if self.verdict not in VERDICTS:
            raise ValueError(f"{where}: verdict = {self.verdict!r}; expected one of {VERDICTS}")
        if self.kind not in KINDS:
            raise ValueError(f"{where}: kind = {self.kind!r}; expected one of {KINDS}")
        if not isinstance(self.rule, Rule):
            raise ValueError(f"{where}: rule must be a Rule, got {type(self.rule).__name__}")
        if not 0.0 < self.confidence < 1.0:
            raise ValueError(f"{where}: confidence = {self.confidence!r}; expected in (0, 1)")
        if isinstance(self.n_seeds, bool) or not isinstance(self.n_seeds, int) or self.n_seeds < 0:
            raise ValueError(f"{where}: n_seeds = {self.n_seeds!r}; expected an int ≥ 0")
        object.__setattr__(self, "labels", {str(k): str(v) for k, v in self.labels.items()})
        object.__setattr__(self, "per_seed", tuple(float(v) for v in self.per_seed))
        numbers = (self.estimate, self.ci_low, self.ci_high)
        if self.verdict == "not run":
            if any(v is not None for v in numbers) or self.n_seeds or self.per_seed:
                raise ValueError(f"{where}: a claim that was not run has no numbers")
            return
        if any(v is None or not math.isfinite(v) for v in numbers):
            raise ValueError(f"{where}: estimate and interval must be finite, got {numbers}")
        low, high = cast(float, self.ci_low), cast(float, self.ci_high)
        if low > high:
            raise ValueError(f"{where}: ci_low = {low} is above ci_high = {high}")
        if self.verdict in ("holds", "does not hold"):
            decided: Verdict = "holds" if self.rule.decide(low, high) else "does not hold"
            if decided != self.verdict:
                raise ValueError(
                    f"{where}: verdict {self.verdict!r} contradicts its rule "
                    f"({self.rule.describe(self.confidence)}, interval [{low}, {high}])"
                )
        elif not self.note:
            raise ValueError(f"{where}: an uninformative claim needs a note saying why")

    # -- constructors ------------------------------------------------------------------------
    @classmethod
    def from_interval(
        cls,
        statement: str,
        document: str,
        *,
        statistic: str,
        estimate: float,
        ci_low: float,
        ci_high: float,
        rule: Rule,
        n_seeds: int,
        per_seed: Sequence[float] = (),
        kind: Kind = "reproduction",
        labels: Mapping[str, str] | None = None,
        compared: tuple[float, float] | None = None,
        relative_pct: float | None = None,
        confidence: float = 0.95,
        uninformative: str | None = None,
        asserted: bool = False,
    ) -> Claim:
        """A claim from an estimate and an interval computed by the caller.

        For statistics the other constructors do not cover (a ratio of means bootstrapped
        within two groups, an alignment difference bootstrapped over teams). The verdict is
        ``uninformative`` when ``uninformative`` gives a reason or fewer than
        :data:`MIN_SEEDS` seeds stand behind the interval, else the rule's.
        """
        note = uninformative or ""
        if not note and n_seeds < MIN_SEEDS:
            note = f"{n_seeds} seed(s): an interval needs at least {MIN_SEEDS}"
        verdict: Verdict
        if note:
            verdict = "uninformative"
        else:
            verdict = "holds" if rule.decide(float(ci_low), float(ci_high)) else "does not hold"
        rel = None if relative_pct is None or math.isnan(relative_pct) else float(relative_pct)
        return cls(
            statement=statement,
            document=document,
            statistic=statistic,
            estimate=float(estimate),
            ci_low=float(ci_low),
            ci_high=float(ci_high),
            rule=rule,
            verdict=verdict,
            n_seeds=int(n_seeds),
            per_seed=tuple(float(v) for v in per_seed),
            kind=kind,
            labels=dict(labels or {}),
            compared=None if compared is None else (float(compared[0]), float(compared[1])),
            relative_pct=rel,
            confidence=confidence,
            note=note,
            asserted=asserted,
        )

    @classmethod
    def paired(
        cls,
        a: Any,
        b: Any,
        statement: str,
        document: str,
        *,
        quantity: str,
        rule: Rule | None = None,
        statistic: Statistic = "mean",
        kind: Kind = "reproduction",
        labels: Mapping[str, str] | None = None,
        n_boot: int = 2000,
        confidence: float = 0.95,
        seed: int = 0,
        uninformative: str | None = None,
        asserted: bool = False,
    ) -> Claim:
        """A paired difference ``a − b`` by seed (bootstrap over seeds; rule default: CI > 0).

        Args:
            a, b: ``(n_seeds,)`` results of the same seeds (seed i of ``a`` and of ``b`` share
                their environment keys and evaluation episodes).
            statement, document: see :class:`Claim`.
            quantity: what ``a`` and ``b`` measure (``"final G"``), for the statistic's text.
            rule: the decision rule (default :meth:`Rule.above` 0: ``a`` beats ``b``).
            statistic: of the per-seed differences (``"mean"``, ``"iqm"``, ``"median"``).
            kind, labels, uninformative, asserted: see :meth:`from_interval`.
            n_boot, confidence, seed: the bootstrap (seeds resampled with replacement).
        """
        diff = paired_difference(
            a, b, n_boot=n_boot, confidence=confidence, seed=seed, statistic=statistic
        )
        arr_a, arr_b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        return cls.from_interval(
            statement,
            document,
            statistic=f"{quantity}, paired difference by seed ({diff.statistic_name}); "
            f"{n_boot} bootstrap resamples of the seeds",
            estimate=diff.mean,
            ci_low=diff.low,
            ci_high=diff.high,
            rule=rule or Rule.above(0.0),
            n_seeds=diff.n,
            per_seed=(arr_a - arr_b).tolist(),
            kind=kind,
            labels=labels,
            compared=(float(iqm(arr_a)), float(iqm(arr_b))),
            relative_pct=relative_improvement(arr_a, arr_b),
            confidence=confidence,
            uninformative=uninformative,
            asserted=asserted,
        )

    @classmethod
    def level(
        cls,
        values: Any,
        statement: str,
        document: str,
        *,
        quantity: str,
        rule: Rule,
        kind: Kind = "reproduction",
        labels: Mapping[str, str] | None = None,
        n_boot: int = 2000,
        confidence: float = 0.95,
        seed: int = 0,
        uninformative: str | None = None,
        asserted: bool = False,
    ) -> Claim:
        """A level: the IQM of ``values (n_seeds,)`` with its bootstrap interval over seeds."""
        arr = np.asarray(values, np.float64)
        if arr.ndim != 1:
            raise ValueError(
                f"Claim.level {statement!r}: values must be (n_seeds,), got shape {arr.shape}"
            )
        low, high = bootstrap_ci(arr, iqm, n_boot=n_boot, confidence=confidence, seed=seed)
        return cls.from_interval(
            statement,
            document,
            statistic=f"{quantity}, IQM over seeds; {n_boot} bootstrap resamples of the seeds",
            estimate=float(iqm(arr)),
            ci_low=float(low),
            ci_high=float(high),
            rule=rule,
            n_seeds=int(arr.shape[0]),
            per_seed=arr.tolist(),
            kind=kind,
            labels=labels,
            confidence=confidence,
            uninformative=uninformative,
            asserted=asserted,
        )

    @classmethod
    def not_run(
        cls,
        statement: str,
        document: str,
        *,
        rule: Rule,
        reason: str = "not measured at this size",
        statistic: str = "",
        kind: Kind = "reproduction",
        labels: Mapping[str, str] | None = None,
        asserted: bool = False,
    ) -> Claim:
        """A claim of the document this run does not measure (it stays in the table)."""
        return cls(
            statement=statement,
            document=document,
            statistic=statistic,
            estimate=None,
            ci_low=None,
            ci_high=None,
            rule=rule,
            verdict="not run",
            n_seeds=0,
            kind=kind,
            labels=dict(labels or {}),
            note=reason,
            asserted=asserted,
        )

    # -- conversions -------------------------------------------------------------------------
    @property
    def holds(self) -> bool:
        """True exactly when the verdict is ``holds``."""
        return self.verdict == "holds"

    def to_json(self) -> dict[str, Any]:
        """Plain JSON (None for the numbers of a claim that was not run)."""
        return {
            "statement": self.statement,
            "document": self.document,
            "labels": dict(self.labels),
            "statistic": self.statistic,
            "estimate": self.estimate,
            "ci_low": self.ci_low,
            "ci_high": self.ci_high,
            "confidence": self.confidence,
            "rule": self.rule.to_json(),
            "verdict": self.verdict,
            "kind": self.kind,
            "n_seeds": self.n_seeds,
            "per_seed": list(self.per_seed),
            "compared": None if self.compared is None else list(self.compared),
            "relative_pct": self.relative_pct,
            "note": self.note,
            "asserted": self.asserted,
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Claim:
        """Inverse of :meth:`to_json` (the verdict is checked against the rule again)."""
        compared = data.get("compared")
        return cls(
            statement=data["statement"],
            document=data["document"],
            statistic=data["statistic"],
            estimate=data["estimate"],
            ci_low=data["ci_low"],
            ci_high=data["ci_high"],
            rule=Rule.from_json(data["rule"]),
            verdict=data["verdict"],
            n_seeds=int(data["n_seeds"]),
            per_seed=tuple(data.get("per_seed", ())),
            kind=data.get("kind", "reproduction"),
            labels=dict(data.get("labels", {})),
            compared=None if compared is None else (float(compared[0]), float(compared[1])),
            relative_pct=data.get("relative_pct"),
            confidence=float(data.get("confidence", 0.95)),
            note=data.get("note", ""),
            asserted=bool(data.get("asserted", False)),
        )


def find_claim(claims: Iterable[Claim], statement: str, **labels: str) -> Claim:
    """The one claim with ``statement`` whose labels include ``labels``.

    Raises:
        KeyError: none or several match (the message lists what exists).
    """
    matches = [
        c
        for c in claims
        if c.statement == statement and all(c.labels.get(k) == v for k, v in labels.items())
    ]
    if len(matches) != 1:
        raise KeyError(
            f"{len(matches)} claims match {statement!r} with labels {labels}; "
            f"the claims are {[(c.statement, dict(c.labels)) for c in claims]}"
        )
    return matches[0]


def check_unique(claims: Sequence[Claim]) -> None:
    """Refuse two claims with the same statement and labels (a table row must be findable)."""
    seen: set[tuple[str, tuple[tuple[str, str], ...]]] = set()
    for claim in claims:
        key = (claim.statement, tuple(sorted(claim.labels.items())))
        if key in seen:
            raise ValueError(f"claims: {claim.statement!r} with labels {claim.labels} twice")
        seen.add(key)


# -- the one claims table ------------------------------------------------------------------------
def label_columns(claims: Sequence[Claim]) -> list[str]:
    """Every label name, in order of first appearance (the table's leading columns)."""
    columns: list[str] = []
    for claim in claims:
        columns += [k for k in claim.labels if k not in columns]
    return columns


def _number(value: float | None, digits: int, sign: bool = False) -> str:
    if value is None:
        return "—"
    return f"{value:+.{digits}f}" if sign else f"{value:.{digits}f}"


def measured_text(claim: Claim, digits: int = 3) -> str:
    """``"+6.370 [+4.820, +7.990] (13.280 vs 6.260, +97 %)"``, or ``"—"`` when not run."""
    if claim.estimate is None:
        return "—"
    signed = claim.compared is not None  # a difference reads best with its sign
    text = (
        f"{_number(claim.estimate, digits, signed)} "
        f"[{_number(claim.ci_low, digits, signed)}, {_number(claim.ci_high, digits, signed)}]"
    )
    extra = []
    if claim.compared is not None:
        extra.append(f"{claim.compared[0]:.{digits}f} vs {claim.compared[1]:.{digits}f}")
    if claim.relative_pct is not None:
        extra.append(f"{claim.relative_pct:+.0f} %")
    return text + (f" ({', '.join(extra)})" if extra else "")


def verdict_text(claim: Claim) -> str:
    """The verdict, with the note of an uninformative or not-run claim."""
    return f"{claim.verdict}: {claim.note}" if claim.note else claim.verdict


def claims_rows(claims: Sequence[Claim], digits: int = 3) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the claims table (labels first), as text cells."""
    labels = label_columns(claims)
    header = [
        *labels,
        "claim",
        "the document reports",
        "we measured: estimate [CI]",
        "statistic",
        "rule (fixed before the run)",
        "verdict",
        "kind",
        "claim test",
        "seeds",
    ]
    rows = [
        [
            *(c.labels.get(k, "") for k in labels),
            c.statement,
            c.document,
            measured_text(c, digits),
            c.statistic or "—",
            c.rule.describe(c.confidence),
            verdict_text(c),
            c.kind,
            "asserted" if c.asserted else "reported only",
            str(c.n_seeds),
        ]
        for c in claims
    ]
    return header, rows


def _cell(text: str) -> str:
    # a "|" inside a cell would end it; a newline would end the row
    return text.replace("|", "\\|").replace("\n", " ")


def claims_markdown(claims: Sequence[Claim], digits: int = 3) -> list[str]:
    """The claims table as Markdown lines, followed by a one-line verdict count."""
    header, rows = claims_rows(claims, digits)
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return [*lines, "", verdict_summary(claims)]


def verdict_summary(claims: Sequence[Claim]) -> str:
    """``"3 claims: 2 hold, 1 does not hold (1 sanity check)"``."""
    counts = {v: sum(c.verdict == v for c in claims) for v in VERDICTS}
    names = {"holds": "hold", "does not hold": "do not hold"}
    parts = [f"{n} {names.get(v, v) if n != 1 else v}" for v, n in counts.items() if n]
    sanity = sum(c.kind == "sanity check" for c in claims)
    tail = f" ({sanity} sanity check{'s' if sanity != 1 else ''})" if sanity else ""
    return f"{len(claims)} claim{'s' if len(claims) != 1 else ''}: {', '.join(parts)}{tail}"


def claims_csv(claims: Sequence[Claim]) -> str:
    """The claims as CSV text: labels, then every field (numbers unrounded; per-seed ``;``)."""
    labels = label_columns(claims)
    fields = [
        "statement",
        "document",
        "statistic",
        "estimate",
        "ci_low",
        "ci_high",
        "confidence",
        "rule",
        "verdict",
        "note",
        "kind",
        "asserted",
        "n_seeds",
        "compared_a",
        "compared_b",
        "relative_pct",
        "per_seed",
    ]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([*labels, *fields])
    for c in claims:
        a, b = c.compared if c.compared is not None else ("", "")
        writer.writerow(
            [
                *(c.labels.get(k, "") for k in labels),
                c.statement,
                c.document,
                c.statistic,
                "" if c.estimate is None else repr(c.estimate),
                "" if c.ci_low is None else repr(c.ci_low),
                "" if c.ci_high is None else repr(c.ci_high),
                c.confidence,
                c.rule.describe(c.confidence),
                c.verdict,
                c.note,
                c.kind,
                c.asserted,
                c.n_seeds,
                a,
                b,
                "" if c.relative_pct is None else repr(c.relative_pct),
                ";".join(repr(v) for v in c.per_seed),
            ]
        )
    return buffer.getvalue()


def write_claims(folder: str | Path, claims: Sequence[Claim]) -> tuple[Path, Path]:
    """Write ``claims.json`` and ``claims.csv`` under ``folder``; returns both paths."""
    check_unique(claims)
    base = Path(folder)
    json_path = write_json_atomic(
        base / "claims.json",
        {"format": CLAIMS_FORMAT, "claims": [c.to_json() for c in claims]},
    )
    return json_path, write_text_atomic(base / "claims.csv", claims_csv(claims))


def read_claims(path: str | Path) -> list[Claim]:
    """The claims of a ``claims.json`` written by :func:`write_claims`."""
    data = json.loads(Path(path).read_text())
    if not isinstance(data, dict) or data.get("format") != CLAIMS_FORMAT:
        raise ValueError(f"{path}: not a claims file (expected format {CLAIMS_FORMAT!r})")
    return [Claim.from_json(row) for row in data["claims"]]
