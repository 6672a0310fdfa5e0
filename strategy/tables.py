"""Decision tables: loading, validating and projecting the paper's CSV layout.

A table has one ``sample``/``samples`` column (labels; merged rows are written ``3;26`` as in the
paper's Table 2), a subset of the condition attributes ``a1``..``a5`` and a ``decision`` column
(the grasp configuration 1..6). Values are the paper's discrete classes:

- a1 shape, three classes numbered as the model's ``a1_order`` says (:mod:`strategy.a1_order`);
- a2 weight 0 heavy, 1 medium, 2 light;  a3 volume 0 large, 1 medium, 2 small;
- a4 rotative surface 0/1;  a5 free surrounding space 0/1.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from strategy.errors import TableError

ATTRIBUTES: tuple[str, ...] = ("a1", "a2", "a3", "a4", "a5")
ATTRIBUTE_LEVELS: dict[str, int] = {"a1": 3, "a2": 3, "a3": 3, "a4": 2, "a5": 2}
"""Number of discrete values of each attribute (values are 0 .. levels-1)."""
CONFIGURATIONS: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
SAMPLE_COLUMNS = ("sample", "samples")
DECISION_COLUMN = "decision"


@dataclass(frozen=True)
class DecisionTable:
    """Rows of discrete condition attributes with one decision each; immutable."""

    samples: tuple[str, ...]
    """One label per row (``"16;33"`` for merged rows)."""
    attributes: tuple[str, ...]
    """Condition attribute names, in canonical order (a subset of a1..a5)."""
    values: np.ndarray
    """int64 array (rows, attributes)."""
    decisions: np.ndarray
    """int64 array (rows,) of configurations 1..6."""
    source: str = "<memory>"

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=np.int64).reshape(len(self.samples), len(self.attributes))
        decisions = np.asarray(self.decisions, dtype=np.int64).reshape(len(self.samples))
        values.setflags(write=False)
        decisions.setflags(write=False)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "decisions", decisions)

    def __len__(self) -> int:
        return len(self.samples)

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.attributes.index(name)]

    def restrict(self, attributes: Sequence[str]) -> DecisionTable:
        """Keep only ``attributes`` and merge rows that then agree in attributes and decision.

        This is how the paper builds Table 2 from Table 1: merged labels are joined with ``;``
        in first-occurrence order. Rows with equal attributes but different decisions stay apart.
        """
        missing = [a for a in attributes if a not in self.attributes]
        if missing:
            raise TableError(self.source, missing[0], f"the table has no column {missing[0]!r}")
        keep = [a for a in ATTRIBUTES if a in attributes]
        idx = [self.attributes.index(a) for a in keep]
        groups: dict[tuple[int, ...], list[int]] = {}
        for row, (vals, dec) in enumerate(zip(self.values[:, idx].tolist(), self.decisions.tolist(), strict=True)):
            groups.setdefault((*vals, dec), []).append(row)
        rows = list(groups.values())
        return DecisionTable(
            samples=tuple(";".join(self.samples[r] for r in group) for group in rows),
            attributes=tuple(keep),
            values=self.values[[g[0] for g in rows]][:, idx],
            decisions=self.decisions[[g[0] for g in rows]],
            source=self.source,
        )

    def to_csv_text(self) -> str:
        header = ",".join(("samples", *self.attributes, DECISION_COLUMN))
        lines = [header]
        for label, vals, dec in zip(self.samples, self.values.tolist(), self.decisions.tolist(), strict=True):
            lines.append(",".join((label, *map(str, vals), str(dec))))
        return "\n".join(lines) + "\n"


def _whole_number(text: str, source: str, where: str) -> int:
    try:
        return int(text.strip())
    except ValueError:
        raise TableError(source, where, f"{text.strip()!r} is not a whole number") from None


def parse_table(text: str, source: str = "<memory>") -> DecisionTable:
    """Parse and validate CSV text in Table 1's or Table 2's layout; raise ``TableError`` on any fault."""
    reader = csv.reader(text.splitlines())
    rows = [r for r in reader if any(cell.strip() for cell in r)]
    if not rows:
        raise TableError(source, None, "the table is empty (no header, no rows)")
    header = [h.strip().lower() for h in rows[0]]
    for name in header:
        if name not in (*SAMPLE_COLUMNS, *ATTRIBUTES, DECISION_COLUMN):
            raise TableError(source, name or "header", "unknown column; expected sample(s), a1..a5, decision")
    duplicated = sorted({h for h in header if header.count(h) > 1})
    if duplicated:
        raise TableError(source, duplicated[0], "column appears twice")
    sample_cols = [h for h in header if h in SAMPLE_COLUMNS]
    if not sample_cols:
        raise TableError(source, "samples", "missing column (the sample labels)")
    if len(sample_cols) > 1:
        raise TableError(source, "samples", "give either 'sample' or 'samples', not both")
    if DECISION_COLUMN not in header:
        raise TableError(source, DECISION_COLUMN, "missing column")
    attributes = tuple(a for a in ATTRIBUTES if a in header)
    if not attributes:
        raise TableError(source, "a1..a5", "missing columns: the table has no condition attribute")
    if len(rows) == 1:
        raise TableError(source, None, "the table is empty (a header but no rows)")

    labels: list[str] = []
    values = np.zeros((len(rows) - 1, len(attributes)), dtype=np.int64)
    decisions = np.zeros(len(rows) - 1, dtype=np.int64)
    col = {name: i for i, name in enumerate(header)}
    for r, row in enumerate(rows[1:]):
        line = f"line {r + 2}"
        if len(row) != len(header):
            raise TableError(source, line, f"expected {len(header)} fields, found {len(row)}")
        label = row[col[sample_cols[0]]].strip()
        if not label:
            raise TableError(source, f"{line}, {sample_cols[0]}", "empty sample label")
        if label in labels:
            raise TableError(source, f"{line}, {sample_cols[0]}", f"sample {label!r} appears twice")
        labels.append(label)
        for j, name in enumerate(attributes):
            value = _whole_number(row[col[name]], source, f"{line}, {name}")
            if not 0 <= value < ATTRIBUTE_LEVELS[name]:
                raise TableError(source, f"{line}, {name}",
                                 f"value {value} out of range 0..{ATTRIBUTE_LEVELS[name] - 1}")
            values[r, j] = value
        decision = _whole_number(row[col[DECISION_COLUMN]], source, f"{line}, {DECISION_COLUMN}")
        if decision not in CONFIGURATIONS:
            raise TableError(source, f"{line}, {DECISION_COLUMN}", f"value {decision} is not a configuration 1..6")
        decisions[r] = decision
    return DecisionTable(tuple(labels), attributes, values, decisions, source)


def load_table(path: str | os.PathLike) -> DecisionTable:
    """Read a decision table CSV; a missing or unreadable file is a ``TableError`` too."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise TableError(str(path), None, "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TableError(str(path), None, f"cannot read: {exc}") from None
    return parse_table(text, str(path))


def shipped_table_path(name: str) -> Path:
    """The paper's tables shipped with the package: ``table1_decision_scheme`` or ``table2_reduced_scheme``."""
    return Path(__file__).resolve().parent / "data" / f"{name}.csv"


@dataclass(frozen=True)
class RowComparison:
    """One row of a reference table (the paper's Table 2) against the rows we derived for its samples."""

    reference_samples: tuple[str, ...]
    reference_values: dict[str, int]
    reference_decision: int
    ours: tuple[tuple[tuple[str, ...], dict[str, int], int], ...]
    """Our rows sharing a sample with the reference row: (samples, values, decision)."""
    same: bool
    explanation: str

    def as_dict(self) -> dict:
        return {"reference_samples": list(self.reference_samples), "reference_values": self.reference_values,
                "reference_decision": self.reference_decision, "same": self.same,
                "ours": [{"samples": list(s), "values": v, "decision": d} for s, v, d in self.ours],
                "explanation": self.explanation}


def compare_rows(ours: DecisionTable, reference: DecisionTable) -> tuple[RowComparison, ...]:
    """Row-by-row comparison of two reduced tables that label rows by (merged) sample numbers."""
    out = []
    our_groups = [tuple(s.split(";")) for s in ours.samples]
    for r, label in enumerate(reference.samples):
        ref_samples = tuple(label.split(";"))
        ref_values = {a: int(v) for a, v in zip(reference.attributes, reference.values[r].tolist(), strict=True)}
        ref_dec = int(reference.decisions[r])
        mine = []
        for i, group in enumerate(our_groups):
            if set(group) & set(ref_samples):
                values = {a: int(ours.column(a)[i]) for a in reference.attributes if a in ours.attributes}
                mine.append((group, values, int(ours.decisions[i])))
        same = (len(mine) == 1 and set(mine[0][0]) == set(ref_samples) and mine[0][1] == ref_values
                and mine[0][2] == ref_dec)
        if same:
            explanation = "same"
        elif not mine:
            explanation = "no derived row has these samples"
        else:
            parts = []
            for group, values, dec in mine:
                diff = [f"{a}={values[a]} (paper {ref_values[a]})" for a in ref_values if values.get(a) != ref_values[a]]
                what = ", ".join(diff) if diff else "same values"
                if dec != ref_dec:
                    what += f", decision {dec} (paper {ref_dec})"
                parts.append(f"samples {';'.join(group)}: {what}")
            extra = sorted(set().union(*(set(g) for g, _, _ in mine)) - set(ref_samples), key=str)
            missing = sorted(set(ref_samples) - set().union(*(set(g) for g, _, _ in mine)), key=str)
            note = f"the paper merges samples {', '.join(ref_samples)} into one row, but their values differ: " \
                if len(mine) > 1 else ""
            explanation = note + "; ".join(parts)
            if extra:
                explanation += f"; our row also holds samples {', '.join(extra)}"
            if missing:
                explanation += f"; samples {', '.join(missing)} are not in our rows"
        out.append(RowComparison(ref_samples, ref_values, ref_dec, tuple(mine), same, explanation))
    return tuple(out)
