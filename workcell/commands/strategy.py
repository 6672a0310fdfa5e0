"""``workcell strategy reduct|train|evaluate``: the grasp-strategy model from the command line.

CLI glue only: the work is in :mod:`strategy`. Strategy errors (bad tables, bad model files) become
``InputError`` (exit code 2, one line naming the file, the field and the problem). JSON goes to
``--json``; the human-readable summary goes to standard error.
"""

from __future__ import annotations

import argparse
import io
import logging
import sys
from pathlib import Path

import numpy as np

from strategy.errors import StrategyError
from workcell.core.errors import InputError
from workcell.core.output import atomic_write_bytes, write_json

log = logging.getLogger(__name__)


def _say(text: str) -> None:
    sys.stderr.write(text + "\n")


def _table(path: str):
    from strategy.tables import load_table

    return load_table(path)


def _is_paper_table1(table) -> bool:
    from strategy.tables import load_table, shipped_table_path

    ref = load_table(shipped_table_path("table1_decision_scheme"))
    return (table.samples == ref.samples and table.attributes == ref.attributes
            and np.array_equal(table.values, ref.values) and np.array_equal(table.decisions, ref.decisions))


def _reduct(args: argparse.Namespace) -> int:
    from strategy.roughsets import analyse
    from strategy.tables import compare_rows, load_table, shipped_table_path

    table = _table(args.table)
    report = analyse(table)
    doc = {
        "table": str(args.table),
        "attributes": list(report.attributes),
        "dependency": report.dependency,
        "consistent": report.consistent,
        "boundary": [{"samples": list(b.samples), "values": b.values, "decisions": list(b.decisions)}
                     for b in report.boundary],
        "reduct": list(report.reduct),
        "reducts": [list(r) for r in report.reducts],
        "core": list(report.core),
        "quick_reduct": list(report.quick_reduct),
        "dispensable": [a for a in report.attributes if a not in report.core],
        "reduced_table": [{"samples": s, "values": dict(zip(report.reduced.attributes, v, strict=True)),
                           "decision": d} for s, v, d in zip(report.reduced.samples, report.reduced.values.tolist(),
                                                             report.reduced.decisions.tolist(), strict=True)],
        "rules": [r.as_dict() for r in report.rules],
    }
    if _is_paper_table1(table):
        paper = load_table(shipped_table_path("table2_reduced_scheme"))
        comparison = compare_rows(report.reduced, paper)
        doc["comparison_with_paper_table2"] = [c.as_dict() for c in comparison]
    _say(f"{args.table}: {len(table)} rows, dependency gamma = {report.dependency:.3f}"
         + ("" if report.consistent else f", INCONSISTENT: {len(report.boundary)} boundary classes"))
    for b in report.boundary:
        _say(f"  boundary: samples {', '.join(b.samples)} share {b.values} but have decisions {list(b.decisions)}")
    _say(f"reducts: {report.reducts}; core: {report.core}; reduct used: {report.reduct}; "
         f"QuickReduct: {report.quick_reduct}")
    _say(f"reduced table: {len(report.reduced)} rows; {len(report.rules)} minimal rules")
    for c in doc.get("comparison_with_paper_table2", []):
        if not c["same"]:
            _say(f"  differs from the paper's Table 2 at {';'.join(c['reference_samples'])}: {c['explanation']}")
    write_json(args.json, doc)
    return 0


def _train(args: argparse.Namespace) -> int:
    from strategy import model, model_io
    from strategy.tables import shipped_table_path

    table = _table(args.table or shipped_table_path("table1_decision_scheme"))
    trained = model.train(table, seed=args.seed, a1_order=args.a1_order)
    _say(f"trained on {table.source} (seed {trained.seed}, a1 order {trained.a1_order!r}): reduct {trained.reduct}, "
         f"{len(trained.table)} training rows")
    for name in model.NETWORKS:
        s = trained.selection[name]
        _say(f"  {name}: {s['chosen']}; leave-one-out {s['loo_correct']}/{s['loo_total']} "
             f"({100 * s['loo_accuracy']:.1f} %), training rows reproduced {s['fit_correct']}/{s['loo_total']}")
    if args.model:
        atomic_write_bytes(args.model, model_io.dumps(trained).encode())
        _say(f"model written to {args.model}")
    else:
        _say("no --model given: the model was not saved")
    return 0


def predictions(trained, table) -> dict:
    """Per network: correct, total, accuracy and each sample's prediction (BP/RBF with their real output)."""
    x = trained.inputs(table)
    y = table.decisions
    out = {}
    for name, net in (("bp", trained.bp), ("rbf", trained.rbf)):
        values = np.atleast_1d(net.value(x))
        pred = np.atleast_1d(net.predict(x))
        out[name] = {"rows": [{"samples": s, "decision": int(d), "output": float(v), "prediction": int(p),
                               "correct": bool(p == d)} for s, d, v, p in zip(table.samples, y, values, pred, strict=True)]}
    post = trained.pnn.posteriors(x)
    pred = np.asarray(trained.pnn.predict(x))
    out["pnn"] = {"rows": [{"samples": s, "decision": int(d), "prediction": int(p), "correct": bool(p == d),
                            "posteriors": dict(zip(map(str, trained.pnn.classes), map(float, q), strict=True))}
                           for s, d, p, q in zip(table.samples, y, np.atleast_1d(pred), post, strict=True)]}
    for name in out:
        correct = sum(r["correct"] for r in out[name]["rows"])
        out[name] = {"correct": correct, "total": len(table), "accuracy": correct / len(table)} | out[name]
        out[name]["predictions"] = [r["prediction"] for r in out[name]["rows"]]
    return out


def _plot(path: str, table, result: dict) -> None:
    """Figure 8 of the paper: each network's output per sample against the decisions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(table)
    idx = np.arange(1, n + 1)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.22 * n + 2), 4.0), dpi=120)
    ax.plot(idx, table.decisions, "ks", mfc="none", ms=9, label="decision")
    ax.plot(idx, [r["output"] for r in result["bp"]["rows"]], "o-", color="tab:blue", ms=4, lw=0.8,
            label=f"BP ({100 * result['bp']['accuracy']:.0f} %)")
    ax.plot(idx, [r["output"] for r in result["rbf"]["rows"]], "^-", color="tab:green", ms=4, lw=0.8,
            label=f"RBF ({100 * result['rbf']['accuracy']:.0f} %)")
    ax.plot(idx, result["pnn"]["predictions"], "x", color="tab:red", ms=7, mew=1.5,
            label=f"PNN ({100 * result['pnn']['accuracy']:.0f} %)")
    ax.set_xlabel("sample")
    ax.set_ylabel("grasp configuration")
    ax.set_yticks(range(1, 7))
    ax.set_xticks(idx)
    ax.set_xticklabels(table.samples, rotation=90, fontsize=6)
    ax.set_title(f"Networks' outputs against the decisions ({Path(table.source).name})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.25))
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def _evaluate(args: argparse.Namespace) -> int:
    from strategy import model_io

    table = _table(args.table)
    trained = model_io.load(args.model) if args.model else model_io.load()
    result = predictions(trained, table)
    dropped = [a for a in table.attributes if a not in trained.reduct]
    doc = {"table": str(args.table), "model": str(args.model or model_io.DEFAULT_MODEL),
           "reduct": list(trained.reduct), "ignored_columns": dropped} | result
    for name in ("bp", "rbf", "pnn"):
        r = result[name]
        _say(f"{name}: {r['correct']}/{r['total']} correct ({100 * r['accuracy']:.1f} %)")
    if dropped:
        _say(f"columns {', '.join(dropped)} are not in the reduct and were ignored")
    if args.plot:
        _plot(args.plot, table, result)
    write_json(args.json, doc)
    return 0


def run(args: argparse.Namespace) -> int:
    commands = {"reduct": _reduct, "train": _train, "evaluate": _evaluate}
    try:
        return commands[args.strategy_command](args)
    except StrategyError as exc:
        raise InputError(exc.source, exc.field, exc.problem) from None
