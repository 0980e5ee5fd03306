"""A sweep's report (``hstv-hil sweep report DIR``): one HTML page with the figures inline,
and the same figure as a PNG beside it.

For each metric looked at (``--metric``; default the kind's headline: k_rel_err for steady
turns, path_deviation_max_m for scenarios, total_s for laps): how much of its variance each
input explains alone (its main effect: eta^2 = between-cell variance / total variance, a
numeric input in up to HEAT_BINS bins, a listed one by its values); a heat map over two
inputs (``--x``, ``--y``; default the two that explain the most; the cell's mean) and a
scatter of the metric over each of the SCATTERS inputs that explain the most. Then the worst
cases (largest |metric|; for a yes/no metric such as clean, the cases where it is no) and
the failed ones, each with the command that runs it alone (``sweep case DIR I`` draws it).
"""

from __future__ import annotations

import base64
import html
import io
import itertools
import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from hstv_hil.config import ConfigError
from hstv_hil.sweep.cases import BOOL_METRICS
from hstv_hil.sweep.dataset import FIXED, read_results

#: the metric looked at when none is named: each kind's headline figure
DEFAULT_METRIC = {"steady-turn": "k_rel_err", "scenario": "path_deviation_max_m", "lap": "total_s"}
HEAT_BINS = 10
SCATTERS = 4  # inputs with a scatter plot: those that explain the most
WORST = 12


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def _axis(values: list[Any]) -> tuple[list[str], np.ndarray]:
    """Cell labels and each row's cell: numbers in bins, anything else by value."""
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        x = np.asarray(values, dtype=float)
        lo, hi = float(x.min()), float(x.max())
        distinct = sorted(set(x.tolist()))
        if len(distinct) <= HEAT_BINS:
            return [f"{v:.4g}" for v in distinct], np.searchsorted(distinct, x)
        edges = np.linspace(lo, hi, HEAT_BINS + 1)
        cells = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, HEAT_BINS - 1)
        return [f"{0.5 * (a + b):.4g}" for a, b in itertools.pairwise(edges)], cells
    labels = sorted({str(v) for v in values})
    return labels, np.asarray([labels.index(str(v)) for v in values])


def explained(rows: dict[str, list[Any]], ok: list[int], metric: str, name: str) -> float:
    """The share of the metric's variance over the ok cases that the input explains alone
    (eta^2 of its cells, :func:`_axis`); 0 where the metric does not vary."""
    y = np.asarray([float(rows[metric][i]) for i in ok])
    if y.size < 2 or not np.isfinite(y).all() or y.var() == 0.0:
        return 0.0
    _, cells = _axis([rows[f"in.{name}"][i] for i in ok])
    counts = np.bincount(cells)
    means = np.bincount(cells, weights=y) / np.maximum(counts, 1)
    between = float(np.sum(counts * (means - y.mean()) ** 2)) / y.size
    return between / float(y.var())


def _figure(
    rows: dict[str, list[Any]], ok: list[int], heat_xy: list[str], inputs: list[str], metric: str
) -> Any:
    """The heat map on top, the scatters two a row below: at most 1 100 px wide."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not ok:
        fig, ax = plt.subplots(figsize=(7.0, 1.6))
        ax.axis("off")
        ax.text(0.5, 0.5, f"{metric}: no case gave a value (see the failed cases)", ha="center")
        return fig
    y = np.asarray([float(rows[metric][i]) for i in ok])
    heat = len(heat_xy) == 2
    scatter_rows = math.ceil(len(inputs) / 2)
    fig = plt.figure(figsize=(11.0, 4.6 * heat + 3.4 * scatter_rows), layout="constrained")
    grid = fig.add_gridspec(
        heat + scatter_rows, 2, height_ratios=[4.6] * heat + [3.4] * scatter_rows
    )
    if heat:
        ax = fig.add_subplot(grid[0, :])
        xl, xc = _axis([rows[f"in.{heat_xy[0]}"][i] for i in ok])
        yl, yc = _axis([rows[f"in.{heat_xy[1]}"][i] for i in ok])
        total, count = np.zeros((len(yl), len(xl))), np.zeros((len(yl), len(xl)))
        np.add.at(total, (yc, xc), y)
        np.add.at(count, (yc, xc), 1)
        with np.errstate(invalid="ignore"):
            mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        im = ax.imshow(mean, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(xl)), xl, rotation=30, ha="right", fontsize=8)
        ax.set_yticks(range(len(yl)), yl, fontsize=8)
        ax.set_xlabel(heat_xy[0])
        ax.set_ylabel(heat_xy[1])
        ax.set_title(f"{metric}: mean per cell", fontsize=10)
        fig.colorbar(im, ax=ax)
    for k, name in enumerate(inputs):
        ax = fig.add_subplot(grid[heat + k // 2, k % 2])
        labels, cells = _axis([rows[f"in.{name}"][i] for i in ok])
        numeric = all(
            isinstance(rows[f"in.{name}"][i], int | float)
            and not isinstance(rows[f"in.{name}"][i], bool)
            for i in ok
        )
        x = [float(rows[f"in.{name}"][i]) for i in ok] if numeric else cells
        ax.scatter(x, y, s=8, alpha=0.6)
        if not numeric:
            ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right", fontsize=8)
        ax.set_xlabel(f"{name} (explains {explained(rows, ok, metric, name):.1%})", fontsize=9)
        ax.set_ylabel(metric, fontsize=9)
        ax.grid(alpha=0.3)
    return fig


def _code_line(code: dict[str, Any]) -> str:
    commit = code.get("commit") or "not a git checkout"
    dirty = " (with uncommitted changes)" if code.get("dirty") else ""
    source = str(code.get("source_sha256", "?"))[:16]
    return f"version {code.get('version', '?')}, commit {commit}{dirty}, source sha256 {source}"


def _alone(spec_ref: str, index: int) -> str:
    return f"<code>hstv-hil sweep {html.escape(spec_ref)} --case {index}</code>"


def _table(head: list[str], body: list[list[str]]) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    trs = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in body)
    return f"<table><tr>{th}</tr>{trs}</table>"


def write_report(
    out_dir: Path,
    html_path: Path,
    metrics: list[str] | None = None,
    inputs: list[str] | None = None,
) -> list[Path]:
    """Write the page and its PNG; returns the files written."""
    import matplotlib.pyplot as plt

    info = json.loads((out_dir / "sweep.json").read_text(encoding="utf-8"))
    rows = read_results(out_dir).to_pydict()
    all_inputs = [c[3:] for c in rows if c.startswith("in.")]
    for name in inputs or []:
        if name not in all_inputs:
            raise ConfigError(
                f"--x/--y {name}: not an input of this sweep ({', '.join(all_inputs)})"
            )
    fixed = {name for name, _ in FIXED}
    known = [m for m in rows if m not in fixed and not m.startswith("in.")]
    kind = tomllib.loads(info.get("spec", "")).get("case", {}).get("kind", "")
    headline = DEFAULT_METRIC.get(kind, "")
    metrics = metrics or ([headline] if headline in known else known[:1])
    for m in metrics:
        if m not in known:
            raise ConfigError(f"--metric {m}: not in this sweep ({', '.join(known)})")
    spec_ref = info.get("spec_path") or info["spec_name"]
    n = len(rows["index"])
    failed = [i for i in range(n) if rows["status"][i] != "ok"]
    parts = [
        f"<h1>Sweep {html.escape(info['spec_name'])}</h1>",
        f"<p>{n} of {info['cases']} cases in the dataset, {n - len(failed)} ok, {len(failed)} "
        f"failed; spec digest {info['digest']}; {html.escape(json.dumps(info['versions']))}</p>",
        f"<p>code: {html.escape(_code_line(info.get('code', {})))}</p>",
    ]
    pngs: list[bytes] = []
    for m in metrics:
        ok = [
            i
            for i in range(n)
            if rows["status"][i] == "ok"
            and rows[m][i] is not None
            and math.isfinite(float(rows[m][i]))
        ]
        share = sorted(((explained(rows, ok, m, a), a) for a in all_inputs), key=lambda e: -e[0])
        ranked = [a for _, a in share]
        heat_xy = list(inputs or []) + [a for a in ranked if a not in (inputs or [])]
        fig = _figure(rows, ok, heat_xy[:2] if len(heat_xy) >= 2 else [], ranked[:SCATTERS], m)
        pngs.append(_png(fig))
        plt.close(fig)
        parts.append(f"<h2>{html.escape(m)}</h2>")
        if not ok:
            parts.append(f"<p>No case gave a value of {html.escape(m)}.</p>")
        else:
            parts.append(
                "<p>Share of its variance each input explains alone (main effect, eta&sup2;): "
                + ", ".join(f"{html.escape(a)} {e:.1%}" for e, a in share)
                + "</p>"
            )
        parts.append(f'<img src="data:image/png;base64,{base64.b64encode(pngs[-1]).decode()}">')
        if not ok:
            continue
        if m in BOOL_METRICS:
            worst = [i for i in ok if not rows[m][i]][:WORST]
            title = f"Cases where {m} is no ({sum(1 for i in ok if not rows[m][i])})"
        else:
            worst = sorted(ok, key=lambda i: -abs(float(rows[m][i])))[:WORST]
            title = f"Worst {len(worst)} by |{m}|"
        parts.append(f"<h3>{html.escape(title)}</h3>")
        parts.append(
            _table(
                ["case", m, *all_inputs, "run it alone"],
                [
                    [
                        str(rows["index"][i]),
                        str(rows[m][i]) if m in BOOL_METRICS else f"{float(rows[m][i]):.5g}",
                        *(html.escape(str(rows[f"in.{a}"][i])) for a in all_inputs),
                        _alone(spec_ref, rows["index"][i]),
                    ]
                    for i in worst
                ],
            )
        )
    if failed:
        parts.append(f"<h2>Failed ({len(failed)})</h2>")
        parts.append(
            _table(
                ["case", "error", "run it alone"],
                [
                    [
                        str(rows["index"][i]),
                        html.escape(rows["error"][i]),
                        _alone(spec_ref, rows["index"][i]),
                    ]
                    for i in failed[:200]
                ],
            )
        )
    style = (
        "body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;font-size:12px}"
        "td,th{border:1px solid #ccc;padding:2px 6px}"
    )
    html_path.parent.mkdir(parents=True, exist_ok=True)
    html_path.write_text(
        f"<html><head><meta charset='utf-8'><style>{style}</style></head><body>"
        + "\n".join(parts)
        + "</body></html>",
        encoding="utf-8",
    )
    png_path = html_path.with_suffix(".png")
    png_path.write_bytes(pngs[0])
    return [html_path, png_path]
