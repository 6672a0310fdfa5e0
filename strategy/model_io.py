"""Saving and loading a :class:`strategy.model.StrategyModel` as JSON with a format version (never pickle).

A file of another format or version, or one that is corrupt or incomplete, raises
:class:`strategy.errors.ModelError` naming the file and the field.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from strategy import bp, fcm, pnn, rbf
from strategy.errors import ModelError
from strategy.model import StrategyModel
from strategy.roughsets import Rule
from strategy.tables import DecisionTable

FORMAT = "fruit-workcell/grasp-strategy-model"
FORMAT_VERSION = 2
"""2: the discretizer stores ``a1_order`` (version 1 had the paper-text a1 numbering implicitly)."""
DEFAULT_MODEL = Path(__file__).resolve().parent / "data" / "default_model.json"


def to_document(model: StrategyModel) -> dict:
    t = model.table
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "seed": model.seed,
        "table_source": Path(model.table_source).name,
        "reduct": list(model.reduct),
        "core": list(model.core),
        "rules": [r.as_dict() for r in model.rules],
        "table": {"samples": list(t.samples), "attributes": list(t.attributes),
                  "values": t.values.tolist(), "decisions": t.decisions.tolist()},
        "discretizer": model.discretizer.to_dict(),
        "networks": {"pnn": model.pnn.to_dict(), "rbf": model.rbf.to_dict(), "bp": model.bp.to_dict()},
        "selection": model.selection,
    }


def dumps(model: StrategyModel) -> str:
    return json.dumps(to_document(model), indent=1, allow_nan=False) + "\n"


def _finite(obj: object) -> bool:
    if isinstance(obj, float):
        return math.isfinite(obj)
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, list):
        return all(_finite(v) for v in obj)
    return True


def from_document(doc: object, source: str) -> StrategyModel:
    if not isinstance(doc, dict):
        raise ModelError(source, None, "not a model document (expected a JSON object)")
    if doc.get("format") != FORMAT:
        raise ModelError(source, "format", f"expected {FORMAT!r}, found {doc.get('format')!r}")
    if doc.get("format_version") != FORMAT_VERSION:
        raise ModelError(source, "format_version",
                         f"version {doc.get('format_version')!r} is not supported (this build reads {FORMAT_VERSION}); "
                         "retrain with 'workcell strategy train'")
    field = "document"
    try:
        field = "table"
        t = doc["table"]
        table = DecisionTable(tuple(t["samples"]), tuple(t["attributes"]), np.asarray(t["values"], dtype=np.int64),
                              np.asarray(t["decisions"], dtype=np.int64), source)
        field = "rules"
        rules = tuple(Rule(tuple((str(k), int(v)) for k, v in r["conditions"].items()), int(r["decision"]),
                           tuple(r["support"])) for r in doc["rules"])
        field = "discretizer"
        discretizer = fcm.Discretizer.from_dict(doc["discretizer"])
        field = "networks"
        nets = doc["networks"]
        field = "networks.pnn"
        pnn_net = pnn.PNN.from_dict(nets["pnn"])
        field = "networks.rbf"
        rbf_net = rbf.RBFNetwork.from_dict(nets["rbf"])
        field = "networks.bp"
        bp_net = bp.BPNetwork.from_dict(nets["bp"])
        field = "reduct"
        reduct = tuple(str(a) for a in doc["reduct"])
        if reduct != table.attributes:
            raise ValueError("reduct and training table columns differ")
        for name, width in (("pnn", pnn_net.patterns.shape[1]), ("rbf", rbf_net.centres.shape[1]),
                            ("bp", len(bp_net.input_low))):
            if width != len(reduct):
                field = f"networks.{name}"
                raise ValueError(f"expects {width} inputs, the reduct has {len(reduct)}")
        field = "selection"
        if not _finite(doc["networks"]):
            raise ValueError("non-finite number")
        return StrategyModel(discretizer, reduct, tuple(doc["core"]), rules, table, pnn_net, rbf_net, bp_net,
                             dict(doc["selection"]), int(doc["seed"]), str(doc.get("table_source", "")))
    except KeyError as exc:
        raise ModelError(source, field, f"missing key {exc.args[0]!r}") from None
    except (TypeError, ValueError, AttributeError) as exc:
        raise ModelError(source, field, f"corrupt: {exc}") from None


def load(path: str | os.PathLike = DEFAULT_MODEL) -> StrategyModel:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ModelError(str(path), None, "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(str(path), None, f"cannot read: {exc}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelError(str(path), f"line {exc.lineno}", f"corrupt JSON: {exc.msg}") from None
    return from_document(doc, str(path))
