"""The result table of a sweep: one row per run record, spec columns then summary columns."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from mjcsd.sweep.specs import RunSpec

def _flatten(prefix: str, value: Any, into: dict[str, Any]) -> None:
    if isinstance(value, Mapping) and value:
        for name, inner in value.items():
            _flatten(f"{prefix}.{name}" if prefix else str(name), inner, into)
    else:
        into[prefix] = value


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(a == b)
    except Exception:  # noqa: BLE001 - e.g. arrays; treat as different
        return False


def _frame(records: Sequence[Mapping[str, Any]]):
    import pandas as pd

    rows = []
    any_error = any(record["status"] == "error" for record in records)
    for record in records:
        spec: RunSpec = record["spec"]
        row: dict[str, Any] = {"key": spec.key, "condition": spec.condition, "seed": spec.seed}
        _flatten("", dict(spec.params), row)
        if record["status"] == "error":
            row["outcome"] = "error"
        summary: dict[str, Any] = {}
        _flatten("", record.get("summary") or {}, summary)
        for name, value in summary.items():
            if name in row and not _same(row[name], value):
                row[f"result_{name}"] = value
            elif name not in row:
                row[name] = value
        if any_error:
            row["error"] = record["error"]["message"] if record["status"] == "error" else None
        rows.append(row)
    columns = ["key", "condition", "seed"]
    for row in rows:
        columns += [name for name in row if name not in columns]
    return pd.DataFrame(rows, columns=columns)
