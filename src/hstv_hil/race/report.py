"""`hstv-hil race report`: one self-contained HTML file (figures embedded as PNG) per
campaign. The report unblinds: it names the law behind each letter."""

from __future__ import annotations

import base64
import html
import io
import math
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hstv_hil.race.analysis import (
    MIN_LAPS_AUTOMATIC,
    Completion,
    MeasureAnalysis,
    campaign_cells,
    completion,
    study,
)
from hstv_hil.race.campaign import CRITERIA, Campaign, law_label
from hstv_hil.race.limit import ranked
from hstv_hil.race.plots import draw_course, law_colour
from hstv_hil.race.stats import LawSummary, summarise
from hstv_hil.race.timing import LapResult
from hstv_hil.scenarios.course import Course
from hstv_hil.verify.plots import _pyplot

MEASURE_PLOTS: tuple[tuple[str, str], ...] = (
    ("path_deviation_rms_m", "path deviation RMS, m"),
    ("path_deviation_max_m", "path deviation max, m"),
    ("steering_reversals_per_min", "steering reversals / min"),
    ("steering_rate_rms_deg_s", "steering rate RMS, deg/s"),
    ("lateral_accel_peak_m_s2", "peak lateral acceleration, m/s²"),
    ("mean_speed_kmh", "mean speed, km/h"),
)
CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f0f0ec; } td.l, th.l { text-align: left; }
img { max-width: 100%; border: 1px solid #eee; } .note { color: #555; font-size: 0.9em; }
"""


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    _pyplot().close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


#: The smallest span a panel's value axis shows, in its units: differences smaller than this
#: do not matter, so they must not fill a panel (a lap time axis of 15.730-15.735 s made 5 ms
#: of noise look like a result). Measures not named here: 10 % of the largest value.
MIN_SPAN = {
    "lap time, s": 1.0,
    "penalties, s": 2.0,
    "lap time + penalties, s": 1.0,
    "cones hit per lap": 2.0,
    "gates missed per lap": 2.0,
    "time off the course per lap, s": 1.0,
    "mean speed, km/h": 2.0,
}


def _meaningful_span(ax: Any, values: list[float], label: str) -> None:
    """Widen the axis to MIN_SPAN around the data (never below 0 for a count or a time)."""
    if not values:
        return
    lo, hi = min(values), max(values)
    span = MIN_SPAN.get(label, 0.1 * max(abs(lo), abs(hi), 1e-9))
    if hi - lo >= span:
        return
    mid = 0.5 * (lo + hi)
    bottom = mid - 0.5 * span
    if lo >= 0.0 and bottom < 0.0:
        bottom = 0.0
    ax.set_ylim(bottom - 0.05 * span, bottom + 1.05 * span)


def _strip(ax: Any, laws: list[LawSummary], key: Callable[[LapResult], float], label: str) -> None:
    """Every lap as a dot per law, the mean as a bar; the axis at least MIN_SPAN wide."""
    for i, s in enumerate(laws):
        v = np.asarray(s.lap_values(key))
        if v.size == 0:
            continue
        jitter = np.linspace(-0.15, 0.15, v.size) if v.size > 1 else np.zeros(1)
        ax.scatter(i + jitter, v, s=14, color=law_colour(i), alpha=0.8, zorder=3)
        ax.hlines(v.mean(), i - 0.3, i + 0.3, color="#222", lw=2, zorder=4)
    _meaningful_span(ax, [v for s in laws for v in s.lap_values(key)], label)
    ax.set_xticks(range(len(laws)), [s.letter for s in laws])
    ax.set_title(label, fontsize=9)
    ax.ticklabel_format(axis="y", useOffset=False)
    ax.grid(axis="y", alpha=0.3)


def _strips_figure(
    laws: list[LawSummary], panels: tuple[tuple[Callable[[LapResult], float], str], ...]
) -> str:
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(11, 3.2))
    for ax, (key, label) in zip(axes, panels, strict=True):
        _strip(ax, laws, key, label)
    fig.tight_layout()
    return _png(fig)


TIME_PANELS: tuple[tuple[Callable[[LapResult], float], str], ...] = (
    (lambda lap: lap.lap_time_s, "lap time, s"),
    (lambda lap: lap.penalty_s, "penalties, s"),
    (lambda lap: lap.total_s, "lap time + penalties, s"),
)
PENALTY_PANELS: tuple[tuple[Callable[[LapResult], float], str], ...] = (
    (lambda lap: lap.cones_hit, "cones hit per lap"),
    (lambda lap: lap.gates_missed, "gates missed per lap"),
    (lambda lap: lap.off_course_s, "time off the course per lap, s"),
)


def _measure(name: str) -> Callable[[LapResult], float]:
    return lambda lap: float(getattr(lap.measures, name))


def _measures_figure(laws: list[LawSummary]) -> str:
    plt = _pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(11, 5.6))
    for ax, (name, label) in zip(axes.flat, MEASURE_PLOTS, strict=True):
        _strip(ax, laws, _measure(name), label)
    fig.tight_layout()
    return _png(fig)


def _ratings_figure(laws: list[LawSummary]) -> str:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(11, 3.4))
    criteria = (*CRITERIA, "overall")
    width = 0.8 / max(len(laws), 1)
    for i, s in enumerate(laws):
        est = [s.rating(c) for c in criteria]
        x = np.arange(len(criteria)) + (i - (len(laws) - 1) / 2) * width
        ax.bar(x, [e.mean for e in est], width, color=law_colour(i), label=s.letter)
        err = [e.half_width if e.n > 1 else 0.0 for e in est]
        ax.errorbar(x, [e.mean for e in est], yerr=err, fmt="none", ecolor="#222", capsize=3)
    ax.set_xticks(range(len(criteria)), [f"{c} (10 = best)" for c in criteria])
    ax.set_ylim(0, 10.5)
    ax.set_ylabel("rating, mean ± 95 % CI")
    ax.legend(ncol=len(laws), fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return _png(fig)


def _paths_figure(campaign: Campaign, laws: list[LawSummary]) -> str:
    """Every law's paths overlaid on the whole course, and zoomed on the stretch where the
    laws' mean lateral offsets differ most (found along the lane, ZOOM_M long)."""
    plt = _pyplot()
    course = campaign.course()
    fig, (whole, zoom) = plt.subplots(2, 1, figsize=(11, 7.5))
    for ax in (whole, zoom):
        draw_course(ax, course, labels=ax is whole)
        for i, s in enumerate(laws):
            for j, lap in enumerate(s.laps):
                label = f"{s.letter}" if j == 0 else None
                ax.plot(
                    lap.path_x_m, lap.path_y_m, color=law_colour(i), lw=0.9, alpha=0.7, label=label
                )
    whole.legend(fontsize=8, ncol=len(laws))
    whole.set_title("every lap of every law", fontsize=9)
    lo, hi = _widest_spread(course, laws)
    window = (course.station_m >= lo) & (course.station_m <= hi)
    if window.any():
        xy = course.xy[window]
        x0, x1 = float(xy[:, 0].min()) - 2.0, float(xy[:, 0].max()) + 2.0
        ys = [
            y
            for s in laws
            for lap in s.laps
            for x, y in zip(lap.path_x_m, lap.path_y_m, strict=True)
            if x0 <= x <= x1
        ] or list(xy[:, 1])
        zoom.set_xlim(x0, x1)
        zoom.set_ylim(min(ys) - 1.0, max(ys) + 1.0)  # the paths, 1 m around them
        zoom.set_aspect("auto")
        zoom.set_title(
            f"zoomed where the laws' paths differ most: {lo:.0f}-{hi:.0f} m along "
            "the lane (not to scale)",
            fontsize=9,
        )
    fig.tight_layout()
    return _png(fig)


ZOOM_M = 40.0


def _widest_spread(course: Course, laws: list[LawSummary]) -> tuple[float, float]:
    """The ZOOM_M stretch of the lane where the laws' mean lateral offsets are furthest
    apart (the whole lane when there is one law or no path)."""
    step = 2.0
    bins = np.arange(0.0, course.length_m + step, step)
    means = []
    for s in laws:
        offsets: list[list[float]] = [[] for _ in bins]
        for lap in s.laps:
            hint = None
            for x, y in zip(lap.path_x_m, lap.path_y_m, strict=True):
                hint, station, lateral = course.locate(x, y, hint)
                offsets[min(int(station // step), len(bins) - 1)].append(lateral)
        means.append([float(np.mean(o)) if o else np.nan for o in offsets])
    if len(means) < 2:
        return 0.0, float(course.length_m)
    with warnings.catch_warnings():  # stretches no lap reached: nan, then 0
        warnings.simplefilter("ignore", RuntimeWarning)
        spread = np.nanmax(means, axis=0) - np.nanmin(means, axis=0)
    spread = np.nan_to_num(spread)
    width = max(int(ZOOM_M / step), 1)
    score = np.convolve(spread, np.ones(width), mode="valid")
    start = int(np.argmax(score)) * step
    return start, start + ZOOM_M


def _differences_figure(analyses: list[MeasureAnalysis], names: dict[str, str]) -> str | None:
    """Each law's difference to the best law with its 95 % CI, the SESOI band shaded."""
    shown = [
        a
        for a in analyses
        if (a is analyses[0] or "overall" in a.measure.name)
        and any(math.isfinite(c.low) and math.isfinite(c.high) for c in a.contrasts)
    ]
    if not shown:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(
        1, len(shown), figsize=(11, 0.6 + 0.55 * len(names) + 1.2), squeeze=False
    )
    for ax, a in zip(axes[0], shown, strict=True):
        sign = 1.0 if a.measure.lower_is_better else -1.0
        best = min(a.means, key=lambda k: sign * a.means[k])
        rows = []
        for c in a.contrasts:
            if best in (c.a, c.b) and math.isfinite(c.low) and math.isfinite(c.high):
                other = c.b if c.a == best else c.a
                flip = 1.0 if c.a == other else -1.0  # other - best
                lo, hi = sorted((flip * c.low, flip * c.high))
                rows.append((other, flip * c.diff, lo, hi))
        for y, (_, d, lo, hi) in enumerate(rows):
            ax.errorbar([d], [y], xerr=[[d - lo], [hi - d]], fmt="o", color="#222", capsize=4)
        sesoi = a.measure.sesoi
        ax.axvspan(-sesoi, sesoi, color="#2ecc71", alpha=0.15, label=f"within ±{sesoi:g}")
        ax.axvline(0.0, color="#888", lw=1)
        ax.set_yticks(range(len(rows)), [f"{o} ({names[o]}) - {best}" for o, *_ in rows])
        ax.set_ylim(-0.7, len(rows) - 0.3)
        span = max([abs(v) for _, _, lo, hi in rows for v in (lo, hi)] + [2 * sesoi])
        ax.set_xlim(-1.15 * span, 1.15 * span)
        ax.set_xlabel(f"difference to the best law ({best}), {a.measure.unit}")
        ax.set_title(f"{a.measure.name} ({a.method})", fontsize=9)
        ax.legend(fontsize=8, loc="lower right")
        ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return _png(fig)


def _per_driver_figure(campaign: Campaign, automatic: bool, who: dict[str, str]) -> str | None:
    """Paired data drawn paired: each driver's mean lap time + penalties (and overall
    rating) per law joined by a line; for the automatic driver, each lap number."""
    letters = sorted(campaign.laws)
    score, ratings = campaign_cells(campaign, automatic)

    def at(values: list[float], k: int) -> float:
        return values[k] if k < len(values) else math.nan

    series: dict[str, dict[str, list[float]]] = {}
    if automatic:  # lap k of every law: the same noise draw
        series["lap time + penalties, s"] = {
            (f"lap {k + 1}" if len(score) == 1 else f"{d} lap {k + 1}"): [
                at(per.get(law, []), k) for law in letters
            ]
            for d, per in score.items()
            for k in range(max(len(v) for v in per.values()))
        }
    else:
        for label, cells in (
            ("lap time + penalties, s", score),
            ("overall rating (10 = best)", ratings["overall"]),
        ):
            series[label] = {
                d: [float(np.mean(per[law])) if law in per else math.nan for law in letters]
                for d, per in cells.items()
            }
    series = {k: v for k, v in series.items() if v}
    if not series:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(series), figsize=(11, 3.4), squeeze=False)
    for ax, (label, lines) in zip(axes[0], series.items(), strict=True):
        for line, values in lines.items():
            label_of = who.get(line, line) if not automatic else line
            ax.plot(range(len(letters)), values, marker="o", lw=1, alpha=0.7, label=label_of)
        ax.set_xticks(range(len(letters)), letters)
        values = [v for vs in lines.values() for v in vs if math.isfinite(v)]
        if "rating" in label:
            ax.set_ylim(0.5, 10.5)
        else:
            _meaningful_span(ax, values, "lap time + penalties, s")
        ax.set_title(f"{label}: one line per {'lap number' if automatic else 'driver'}", fontsize=9)
        if len(lines) <= 8:
            ax.legend(fontsize=7)
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return _png(fig)


def _analysis_tables(analysis: MeasureAnalysis, names: dict[str, str]) -> str:
    m = analysis.measure
    better = "lower" if m.lower_is_better else "higher"
    head = (
        f"<h4>{html.escape(m.name)}, {m.unit} ({better} is better): {analysis.method}</h4>"
        f"<p class=note>{html.escape(analysis.why)}; smallest difference of interest "
        f"{m.sesoi:g} {m.unit}"
        + (f"; {html.escape(analysis.nonparametric)}" if analysis.nonparametric else "")
        + "</p>"
    )
    if not analysis.contrasts:
        return head
    means = "".join(
        f"<tr><td class=l>{k}</td><td class=l>{html.escape(names[k])}</td><td>{v:.2f}</td></tr>"
        for k, v in analysis.means.items()
    )
    pairs = "".join(
        f"<tr><td class=l>{c.a} - {c.b}</td><td>{c.diff:+.2f}</td>"
        f"<td>[{c.low:+.2f}, {c.high:+.2f}]</td><td class=l>{html.escape(c.verdict)}</td></tr>"
        for c in analysis.contrasts
    )
    return (
        head
        + f"<table><tr><th class=l>letter</th><th class=l>law</th><th>mean, {m.unit}</th></tr>"
        + means
        + "</table><table><tr><th class=l>difference</th><th>estimate</th><th>95 % CI</th>"
        + f"<th class=l>verdict</th></tr>{pairs}</table>"
    )


def _limits_table(campaign: Campaign, driver: str, names: dict[str, str]) -> str:
    """The automatic driver ranked by its limit speed (``race limit --campaign``): at the
    course's set speed its lap time measures its own speed keeper, not the law."""
    limits = campaign.limits(driver)
    if not limits:
        return (
            "<p class=note>No limit speeds yet: <code>hstv-hil race limit --campaign "
            f"{html.escape(str(campaign.path))}</code> ranks the automatic driver by the highest "
            "entry speed it gets through without a penalty (its lap time at the set speed "
            "measures its speed keeper, not the law).</p>"
        )

    rows = []
    for place, (letter, r) in enumerate(ranked(limits), start=1):

        def number(k: str, r: Mapping[str, Any] = r) -> str:
            return "-" if r.get(k) is None else f"{r[k]:.2f}"

        rows.append(
            f"<tr><td>{place}</td><td class=l>{letter}</td><td class=l>"
            f"{html.escape(names.get(letter, '?'))}</td><td>{number('limit_kmh')}</td>"
            f"<td>{number('limit_kmh_spread')}</td><td>{r.get('seeds')}</td>"
            f"<td>{number('path_error_rms_m')}</td><td>{number('peak_ay_m_s2')}</td></tr>"
        )
    for letter, r in limits.items():
        if r.get("limit_kmh") is None:  # no place: why instead
            why = list(r.get("no_limit") or ["no limit on some seed"])
            rows.append(
                f"<tr><td>-</td><td class=l>{letter}</td><td class=l>"
                f"{html.escape(names.get(letter, '?'))}</td>"
                f"<td colspan=5 class=l>{html.escape('; '.join(why))}</td></tr>"
            )
    tol = next(iter(limits.values())).get("tolerance_kmh")
    return (
        f"<h4>limit speed, km/h (higher is better; bisection to {tol} km/h)</h4>"
        "<p class=note>The automatic driver is ranked by this: the highest entry speed at which "
        "it gets through the course without a penalty, mean and spread (max - min) over its "
        "seeds; path error and peak lateral acceleration at the limit.</p>"
        "<table><tr><th>place</th><th class=l>letter</th><th class=l>law</th><th>limit</th>"
        "<th>spread</th><th>seeds</th><th>path RMS, m</th><th>peak ay, m/s²</th></tr>"
        + "".join(rows)
        + "</table>"
    )


def _completion_table(rows: list[Completion], names: dict[str, str], who: dict[str, str]) -> str:
    """DNFs as their own measure, each named (they are left out of the lap times)."""
    body = "".join(
        f"<tr><td class=l>{c.law} ({html.escape(names.get(c.law, ''))})</td><td>{c.laps}</td>"
        f"<td>{c.finished}</td><td>{100.0 * c.finished / c.laps if c.laps else 0.0:.0f} %</td>"
        f"<td class=l>{html.escape(', '.join(f'{who[d]} lap {n}' for d, n in c.dnfs)) or '-'}</td>"
        f"<td class=l>{html.escape(', '.join(f'{who[d]} lap {n}' for d, n in c.restarts))}</td>"
        "</tr>"
        for c in rows
    )
    return (
        "<h4>Completion (DNF laps are not in the lap times above)</h4><table><tr>"
        "<th class=l>law</th><th>laps</th><th>finished</th><th>completion</th>"
        "<th class=l>DNF</th><th class=l>restarted (confirmed; left out)</th></tr>"
        f"{body}</table>"
    )


def _unfinished(lap: LapResult) -> str:
    return "" if lap.finished else (" restarted" if lap.restarted else " DNF")


def _practice(campaign: Campaign, driver: str) -> str:
    return "(practice) " if campaign.settings.practice and not campaign.is_automatic(driver) else ""


def _orders_table(campaign: Campaign, who: dict[str, str]) -> str:
    rows = "".join(
        f"<tr><td>{i + 1}</td><td class=l>{html.escape(who[d])}"
        f"{' (automatic)' if campaign.is_automatic(d) else ''}</td>"
        f"<td class=l>{_practice(campaign, d)}{' '.join(campaign.order(d))}</td></tr>"
        for i, d in enumerate(campaign.drivers())
    )
    return (
        "<table><tr><th>arrived</th><th class=l>driver</th><th class=l>order of the laws</th>"
        f"</tr>{rows}</table>"
    )


def _laps_table(campaign: Campaign, who: dict[str, str]) -> str:
    rows = []
    for st in campaign.stints():
        for lap in st.laps:
            m = lap.measures
            cells = (
                f"<td class=l>{html.escape(who[st.driver])}</td><td class=l>{st.letter}</td>"
                f"<td>{st.position}</td><td>{lap.lap}</td>"
                f"<td>{lap.lap_time_s:.2f}{_unfinished(lap)}</td>"
                f"<td>{lap.penalty_s:.1f}</td><td>{lap.total_s:.2f}</td><td>{lap.cones_hit}</td>"
                f"<td>{lap.gates_missed}</td><td>{lap.off_course_s:.2f}</td>"
                f"<td>{m.path_deviation_rms_m:.2f}</td><td>{m.steering_reversals_per_min:.1f}</td>"
                f"<td>{m.steering_rate_rms_deg_s:.1f}</td><td>{m.lateral_accel_peak_m_s2:.2f}</td>"
            )
            rows.append(f"<tr>{cells}</tr>")
    head = "".join(
        f"<th>{h}</th>"
        for h in (
            "driver",
            "law",
            "stint",
            "lap",
            "time s",
            "penalty s",
            "total s",
            "cones",
            "gates missed",
            "off s",
            "dev RMS m",
            "reversals/min",
            "steer rate deg/s",
            "ay peak",
        )
    )
    return f"<table><tr>{head}</tr>{''.join(rows)}</table>"


def aliases(campaign: Campaign, real_names: bool = False) -> dict[str, str]:
    """What the report calls each driver: people D1, D2, ... in the order they arrived (their
    names only with ``real_names``), the automatic driver by its name (it is not a person)."""
    people = [d for d in campaign.drivers() if not campaign.is_automatic(d)]
    out = {d: d for d in campaign.drivers()}
    if not real_names:
        out.update({d: f"D{i + 1}" for i, d in enumerate(people)})
    return out


def write_report(
    campaign: Campaign,
    out: Path,
    sesoi: dict[str, float] | None = None,
    real_names: bool = False,
) -> None:
    """The campaign's HTML report; people pseudonymised (D1, D2, ...) unless ``real_names``."""
    s = campaign.settings
    who = aliases(campaign, real_names)
    base = campaign.controller()[0].law
    names = {k: law_label(law, base) for k, law in campaign.laws.items()}
    laws = summarise(campaign)
    course = campaign.course()
    drivers = campaign.drivers()
    humans = [d for d in drivers if not campaign.is_automatic(d)]
    parts = [
        f"<h1>Race campaign: {html.escape(course.name)}</h1>",
        f"<p>{html.escape(str(campaign.path))} · course {html.escape(course.name)} "
        f"({course.length_m:.0f} m, {html.escape(course.config.description)}) · "
        f"{s.laps} laps per law · controller {html.escape(s.controller)} · vehicle "
        f"{html.escape(s.vehicle)} · drivers: "
        f"{html.escape(', '.join(who[d] for d in drivers) or 'none')}"
        + ("" if real_names else " (pseudonyms; `race report --names` prints the names)")
        + "</p>",
        "<h2>Laws (unblinded)</h2><table><tr><th class=l>letter</th><th class=l>law</th>"
        "<th>laps</th><th>ratings</th></tr>"
        + "".join(
            f"<tr><td class=l>{x.letter}</td><td class=l>{html.escape(names[x.letter])}</td>"
            f"<td>{len(x.laps)}</td><td>{len(x.ratings)}</td></tr>"
            for x in laws
        )
        + "</table>",
        "<h2>Orders</h2><p class=note>"
        + (
            "Each driver's order of the laws: a row of a Williams design (every law in every "
            "position equally often, every law followed by every other equally often), rows "
            "in the order drivers arrived.</p>"
            if campaign.williams_orders
            else "Each driver's order of the laws: shuffled by the seed and the name (a "
            "campaign made before the Williams design).</p>"
        ),
        _orders_table(campaign, who),
        *(
            [f"<p class=note><b>Warning: {html.escape(warning)}.</b></p>"]
            if (warning := campaign.balance()) is not None
            else []
        ),
        "<h2>Analysis by driver</h2><p class=note>The unit is the stint: each driver's mean "
        "per law (finished laps only; DNFs are counted apart), laws compared in pairs over the "
        "drivers who drove both, with the t interval of the per-driver differences (drivers - "
        "1 degrees of freedom), which carries any driver x law interaction; ratings the same. "
        "The automatic driver's laws are paired lap by lap, and get no verdict words with "
        f"fewer than {MIN_LAPS_AUTOMATIC} laps a law. People and the automatic driver are "
        "analysed apart, never pooled. 95 % confidence intervals of the differences, not "
        "adjusted for the pairs (the error rate is per pair: `hstv-hil race analysis-check` "
        'measures it); "faster" / "better" only when the interval lies beyond the smallest '
        'difference of interest; "equivalent" when it lies within it (docs/races.md).</p>',
    ]
    automatic = [d for d in drivers if campaign.is_automatic(d)]
    for group, members, is_auto in (
        ("People", humans, False),
        ("The automatic driver", automatic, True),
    ):
        if not members:
            continue
        parts.append(f"<h3>{group} ({html.escape(', '.join(who[d] for d in members))})</h3>")
        if is_auto:
            parts += [_limits_table(campaign, d, names) for d in members]
        analyses = study(campaign, is_auto, sesoi)
        parts += [_analysis_tables(a, names) for a in analyses]
        parts.append(_completion_table(completion(campaign, is_auto), names, who))
        for alt, png in (
            ("differences to the best law", _differences_figure(analyses, names)),
            ("per driver", _per_driver_figure(campaign, is_auto, who)),
        ):
            if png is not None:
                parts.append(f'<img alt="{alt}, {group.lower()}" src="{png}">')
    if any(x.ratings for x in laws):
        parts += ["<h2>Ratings</h2>", f'<img alt="ratings" src="{_ratings_figure(laws)}">']
    else:
        parts.append(
            f"<p>No ratings yet ({len(humans)} human drivers): the automatic driver does not "
            "rate; people rate each stint in <code>hstv-hil gui --campaign</code>.</p>"
        )
    for label, members in (("people", humans), ("the automatic driver", automatic)):
        mine = summarise(campaign, set(members))  # never both in one figure
        if not any(x.laps for x in mine):
            continue
        parts += [
            f"<h2>Lap times and penalties: {label}</h2>",
            f'<img alt="lap times, {label}" src="{_strips_figure(mine, TIME_PANELS)}">',
            f'<img alt="penalties, {label}" src="{_strips_figure(mine, PENALTY_PANELS)}">',
            f"<h2>Handling measures: {label}</h2><p class=note>Every lap a dot, the mean a "
            "bar (docs/races.md defines each).</p>",
            f'<img alt="handling measures, {label}" src="{_measures_figure(mine)}">',
            f"<h2>Paths on the course: {label}</h2>",
            f'<img alt="paths, {label}" src="{_paths_figure(campaign, mine)}">',
        ]
    comments = [(x.letter, d, c) for x in laws for d, c in x.comments]
    if comments:
        parts.append("<h2>Comments</h2><ul>")
        parts += [
            f"<li><b>{letter}</b>, {html.escape(who[d])}: {html.escape(c)}</li>"
            for letter, d, c in comments
        ]
        parts.append("</ul>")
    parts += ["<h2>Every lap</h2>", _laps_table(campaign, who)]
    page = (
        "<!doctype html><html><head><meta charset=utf-8><title>"
        f"{html.escape(course.name)} campaign</title><style>{CSS}</style></head><body>"
        + "\n".join(parts)
        + "</body></html>"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page, encoding="utf-8")
