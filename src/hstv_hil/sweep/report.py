"""A sweep's report (``hstv-hil sweep report DIR``): one HTML page with the figures inline,
and the same figure as a PNG beside it.

For each metric looked at (``--metric``; default the kind's headline: k_rel_err,
path_deviation_max_m or total_s): a heat map over two inputs (``--x``, ``--y``; default the
first two; the cell's mean; a numeric input in up to HEAT_BINS bins, a listed one by its values)
and a scatter of the metric over each of the first SCATTERS inputs. Then the worst cases
(largest |metric|) and the failed ones, each with the command that runs it alone.
"""

from __future__ import annotations

import base64
import html
import io
import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hstv_hil.config import ConfigError
from hstv_hil.sweep.dataset import FIXED, read_results

#: the metric looked at when none is named: each kind's headline figure
DEFAULT_METRICS = ("k_rel_err", "path_deviation_max_m", "total_s")
HEAT_BINS = 10
SCATTERS = 4  # inputs with a scatter plot, in the spec's order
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


def _figure(rows: dict[str, list[Any]], heat_xy: list[str], inputs: list[str], metric: str) -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [i for i, s in enumerate(rows["status"]) if s == "ok" and rows[metric][i] is not None]
    y = np.asarray([float(rows[metric][i]) for i in ok])
    n_scatter = len(inputs)
    heat = len(heat_xy) == 2
    fig, axes = plt.subplots(1, n_scatter + heat, figsize=(4.3 * (n_scatter + heat), 3.8))
    axes = np.atleast_1d(axes)
    if heat:
        ax = axes[0]
        xl, xc = _axis([rows[f"in.{heat_xy[0]}"][i] for i in ok])
        yl, yc = _axis([rows[f"in.{heat_xy[1]}"][i] for i in ok])
        total, count = np.zeros((len(yl), len(xl))), np.zeros((len(yl), len(xl)))
        np.add.at(total, (yc, xc), y)
        np.add.at(count, (yc, xc), 1)
        with np.errstate(invalid="ignore"):
            mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        im = ax.imshow(mean, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(xl)), xl, rotation=45, fontsize=7)
        ax.set_yticks(range(len(yl)), yl, fontsize=7)
        ax.set_xlabel(heat_xy[0])
        ax.set_ylabel(heat_xy[1])
        ax.set_title(f"{metric}: mean per cell", fontsize=9)
        fig.colorbar(im, ax=ax)
    for ax, name in zip(axes[heat:], inputs, strict=True):
        labels, cells = _axis([rows[f"in.{name}"][i] for i in ok])
        numeric = all(isinstance(rows[f"in.{name}"][i], int | float) for i in ok)
        x = [float(rows[f"in.{name}"][i]) for i in ok] if numeric else cells
        ax.scatter(x, y, s=8, alpha=0.6)
        if not numeric:
            ax.set_xticks(range(len(labels)), labels)
        ax.set_xlabel(name)
        ax.set_ylabel(metric)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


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
    heat_xy = list(inputs or [])
    for name in heat_xy:
        if name not in all_inputs:
            raise ConfigError(
                f"--x/--y {name}: not an input of this sweep ({', '.join(all_inputs)})"
            )
    heat_xy += [a for a in all_inputs if a not in heat_xy][: 2 - len(heat_xy)]
    fixed = {name for name, _ in FIXED}
    known = [m for m in rows if m not in fixed and not m.startswith("in.")]
    metrics = metrics or [m for m in DEFAULT_METRICS if m in known][:1] or known[:1]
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
    ]
    pngs: list[bytes] = []
    for m in metrics:
        fig = _figure(rows, heat_xy, all_inputs[:SCATTERS], m)
        pngs.append(_png(fig))
        plt.close(fig)
        parts.append(f"<h2>{html.escape(m)}</h2>")
        parts.append(f'<img src="data:image/png;base64,{base64.b64encode(pngs[-1]).decode()}">')
        ok = [
            i
            for i in range(n)
            if rows["status"][i] == "ok"
            and rows[m][i] is not None
            and math.isfinite(float(rows[m][i]))
        ]
        worst = sorted(ok, key=lambda i: -abs(float(rows[m][i])))[:WORST]
        parts.append(f"<h3>Worst {len(worst)} by |{html.escape(m)}|</h3>")
        parts.append(
            _table(
                ["case", m, *all_inputs, "run it alone"],
                [
                    [
                        str(rows["index"][i]),
                        f"{float(rows[m][i]):.5g}",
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
