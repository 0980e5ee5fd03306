"""Which law is better, analysed by driver (``race report``), with error rates that hold
(``race analysis-check`` measures them by simulation; docs/races.md, "Analysis").

**The unit is the stint.** A driver drives each law in one stint (a row of the Williams
design). The laps of a stint are not independent: the driver's form that day and their feel
for that law (a driver x law interaction) move all of them together. So every measure is
reduced to one value per driver and law, the stint's mean (lap time + penalties over its
finished laps; a rating is one value already), and laws are compared in pairs over the
drivers who drove both: the paired t interval of the per-driver differences, df = drivers -
1. The interaction is in the differences' spread, so the interval carries it; without one the
interval is still exact for normal data. (Treating laps as independent, or a model without a
driver x law term, gave 22-49 % false positives per pair with a driver x law SD of 0.3-0.8 s;
a normal (Wald z) interval with 4-6 drivers 9-10 %: issue 27's figures.)

The fallback order, each step saying why it ran:

1. two or more drivers with values for both laws of a pair: paired t on stint means;
2. one driver, the automatic driver: lap k of every law had the same draw of its steering
   noise, so its laps pair by lap (paired t by lap); with fewer than MIN_LAPS_AUTOMATIC laps
   a law, no verdict words (one cone decides two laps);
3. otherwise nothing: "too few data".

DNF laps are not lap times: they are left out of the lap-time measure and counted per law as
their own measure (``completion``), named in the report; a restart the driver confirmed
(Backspace in a campaign) is left out of both and listed apart. Ratings are compared the same way
(paired t on per-driver values: valid for 3-12 drivers, where a Wald z is not), with the rank
test beside it (Wilcoxon signed-rank per pair; Friedman across the laws).

A difference counts only as large as it matters: each measure has a smallest difference of
interest (SESOI). The words "faster" / "better" are used only when the CI excludes zero *and*
the SESOI (it lies wholly beyond it); "equivalent" when it lies wholly within +-SESOI;
otherwise the data do not decide. The intervals are not adjusted for the several pairs
compared: the error rate is per pair.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import stats

from hstv_hil.race.campaign import CRITERIA, Campaign
from hstv_hil.race.timing import LapResult

#: the automatic driver's laps per law below which its differences get no verdict words
MIN_LAPS_AUTOMATIC = 5
#: Smallest differences of interest, in each measure's units (``race report --sesoi``).
DEFAULT_SESOI = {"score_s": 0.2, "rating": 1.0}
PAIRED_DRIVERS = "paired t on stint means"
PAIRED_LAPS = "paired by lap"


@dataclass(frozen=True)
class Contrast:
    a: str
    b: str
    diff: float  # a - b
    low: float  # 95 % CI
    high: float
    verdict: str
    n: int = 0  # the drivers (or the automatic driver's laps) the pair was compared over


@dataclass(frozen=True)
class Measure:
    name: str
    unit: str
    lower_is_better: bool
    sesoi: float  # the smallest difference of interest, in ``unit``

    def words(self, a: str, b: str, low: float, high: float) -> str:
        return verdict(a, b, low, high, self.sesoi, self.lower_is_better)


@dataclass(frozen=True)
class MeasureAnalysis:
    measure: Measure
    method: str  # PAIRED_DRIVERS | PAIRED_LAPS | "none"
    why: str
    means: dict[str, float]  # mean per law of the per-driver (stint) values
    contrasts: list[Contrast]
    drivers: int
    nonparametric: str = ""  # Friedman / Wilcoxon


def verdict(a: str, b: str, low: float, high: float, sesoi: float, lower_better: bool) -> str:
    """The words a difference a - b with this CI earns (see the module's docstring)."""
    word = "faster" if lower_better else "better"
    if not (math.isfinite(low) and math.isfinite(high)):
        return f"{a} vs {b}: too few data"
    if -sesoi < low and high < sesoi:
        return f"{a} and {b} equivalent (differ by less than {sesoi:g})"
    a_wins = high < -sesoi if lower_better else low > sesoi
    b_wins = low > sesoi if lower_better else high < -sesoi
    if a_wins:
        return f"{a} {word} than {b} (by more than {sesoi:g})"
    if b_wins:
        return f"{b} {word} than {a} (by more than {sesoi:g})"
    if low > 0 or high < 0:
        return f"{a} and {b} differ, not surely by {sesoi:g} or more: undecided"
    return f"{a} and {b} not separated"


Cells = dict[str, dict[str, list[float]]]  # driver -> law -> values (laps, or one rating)


def complete(cells: Cells) -> tuple[list[str], list[str]]:
    """The laws seen, and the drivers with values for every one of them."""
    laws = sorted({law for per in cells.values() for law in per})
    return laws, sorted(d for d, per in cells.items() if all(per.get(law) for law in laws))


def analyse(cells: Cells, measure: Measure, paired_by_lap: bool = False) -> MeasureAnalysis:
    """The module docstring's fallback order: ``paired_by_lap`` for the automatic driver."""
    laws = sorted({law for per in cells.values() for law in per if per[law]})
    drivers = sorted(d for d, per in cells.items() if sum(bool(per.get(law)) for law in laws) > 1)
    if len(laws) < 2 or not drivers:
        why = "fewer than two laws" if len(laws) < 2 else "no driver has data for two laws"
        return MeasureAnalysis(measure, "none", why, {}, [], 0)
    if len(drivers) == 1:
        if not paired_by_lap:
            return MeasureAnalysis(measure, "none", "one driver: nothing to generalise", {}, [], 1)
        laps = cells[drivers[0]]
        few = min(len(laps.get(law, ())) for law in laws) < MIN_LAPS_AUTOMATIC
        why = "one driver: lap k of every law had the same draw of its steering noise" + (
            f"; fewer than {MIN_LAPS_AUTOMATIC} laps a law: no verdict words" if few else ""
        )
        return _paired(laps, laws, measure, PAIRED_LAPS, why, 1, words=not few)
    stint_means = {d: {law: float(np.mean(v)) for law, v in cells[d].items() if v} for d in drivers}
    why = (
        f"{len(drivers)} drivers: each driver's stint mean per law, laws paired over the "
        "drivers who drove both (t, drivers - 1 df: carries the driver x law interaction)"
    )
    return _paired_by_driver(stint_means, laws, measure, why)


def _interval(d: npt.NDArray[np.float64]) -> tuple[float, float]:
    """The 95 % t interval of the mean of these differences (nan with fewer than two)."""
    n, mean = d.size, float(d.mean())
    if n < 2:
        return math.nan, math.nan
    half = float(stats.t.ppf(0.975, n - 1)) * float(np.std(d, ddof=1)) / math.sqrt(n)
    return mean - half, mean + half


def _paired(
    values: Mapping[str, list[float]],
    laws: list[str],
    measure: Measure,
    method: str,
    why: str,
    drivers: int,
    words: bool = True,
) -> MeasureAnalysis:
    """Laps paired by their number (the automatic driver)."""
    contrasts = []
    for a, b in itertools.combinations(laws, 2):
        n = min(len(values.get(a, ())), len(values.get(b, ())))
        if n == 0:
            contrasts.append(Contrast(a, b, math.nan, math.nan, math.nan, f"{a} vs {b}: no laps"))
            continue
        d = np.asarray(values[a][:n]) - np.asarray(values[b][:n])
        low, high = _interval(d)
        said = measure.words(a, b, low, high) if words else f"{a} vs {b}: too few laps to say"
        contrasts.append(Contrast(a, b, float(d.mean()), low, high, said, n))
    means = {law: float(np.mean(values[law])) for law in laws if values.get(law)}
    return MeasureAnalysis(measure, method, why, means, contrasts, drivers)


def _paired_by_driver(
    means: dict[str, dict[str, float]], laws: list[str], measure: Measure, why: str
) -> MeasureAnalysis:
    contrasts = []
    for a, b in itertools.combinations(laws, 2):
        both = [d for d, per in means.items() if a in per and b in per]
        diff = np.array([means[d][a] - means[d][b] for d in both])
        if not both:
            contrasts.append(Contrast(a, b, math.nan, math.nan, math.nan, f"{a} vs {b}: no "
                                      "driver drove both", 0))  # fmt: skip
            continue
        low, high = _interval(diff)
        contrasts.append(
            Contrast(a, b, float(diff.mean()), low, high, measure.words(a, b, low, high), len(both))
        )
    by_law = {
        law: float(np.mean([per[law] for per in means.values() if law in per])) for law in laws
    }
    return MeasureAnalysis(measure, PAIRED_DRIVERS, why, by_law, contrasts, len(means))


def rank_test(cells: Cells) -> str:
    """Friedman over the drivers with a value for every law (Wilcoxon for two laws)."""
    laws, drivers = complete(cells)
    columns = [[float(np.mean(cells[d][law])) for d in drivers] for law in laws]
    if len(laws) < 2 or len(drivers) < 3:
        return f"rank test: too few drivers ({len(drivers)}) with every law rated"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if len(laws) == 2:
            p = float(stats.wilcoxon(columns[0], columns[1]).pvalue)
            return f"Wilcoxon signed-rank, {len(drivers)} drivers: p = {p:.3g}"
        p = float(stats.friedmanchisquare(*columns).pvalue)
    return f"Friedman, {len(drivers)} drivers, {len(laws)} laws: p = {p:.3g}"


def campaign_cells(campaign: Campaign, automatic: bool) -> tuple[Cells, dict[str, Cells]]:
    """Lap time + penalties (every finished lap) and each rating (one value) by driver and
    law, of the people (``automatic`` False) or of the automatic driver(s); practice stints
    left out."""
    score: Cells = {}
    ratings: dict[str, Cells] = {c: {} for c in (*CRITERIA, "overall")}
    for st in campaign.stints():
        if campaign.is_automatic(st.driver) != automatic:
            continue
        if finished := [lap.total_s for lap in st.laps if lap.finished]:  # a DNF: no time
            score.setdefault(st.driver, {})[st.letter] = finished
        if st.rating is not None:
            for c in CRITERIA:
                ratings[c].setdefault(st.driver, {})[st.letter] = [float(getattr(st.rating, c))]
            ratings["overall"].setdefault(st.driver, {})[st.letter] = [st.rating.overall]
    return score, ratings


@dataclass(frozen=True)
class Completion:
    """DNFs as their own measure: a law's laps, how many were finished, which were not; a
    restart the driver confirmed is none of these (listed apart, left out)."""

    law: str
    laps: int  # restarts not counted
    finished: int
    dnfs: tuple[tuple[str, int], ...]  # (driver, lap)
    restarts: tuple[tuple[str, int], ...] = ()


def completion(campaign: Campaign, automatic: bool) -> list[Completion]:
    by_law: dict[str, list[tuple[str, LapResult]]] = {letter: [] for letter in campaign.laws}
    for st in campaign.stints():
        if campaign.is_automatic(st.driver) == automatic and st.letter in by_law:
            by_law[st.letter] += [(st.driver, lap) for lap in st.laps]
    out = []
    for law, laps in sorted(by_law.items()):
        counted = [(d, lap) for d, lap in laps if not lap.restarted]
        out.append(
            Completion(
                law,
                len(counted),
                sum(lap.finished for _, lap in counted),
                tuple((d, lap.lap) for d, lap in counted if not lap.finished),
                tuple((d, lap.lap) for d, lap in laps if lap.restarted),
            )
        )
    return out


def study(
    campaign: Campaign, automatic: bool, sesoi: Mapping[str, float] | None = None
) -> list[MeasureAnalysis]:
    """Every measure for the people (``automatic`` False) or the automatic driver(s)."""
    limits = {**DEFAULT_SESOI, **(sesoi or {})}
    score, ratings = campaign_cells(campaign, automatic)
    measure = Measure("lap time + penalties", "s", True, limits["score_s"])
    out = [analyse(score, measure, paired_by_lap=automatic)]
    if not automatic:
        for name, cells in ratings.items():
            a = analyse(cells, Measure(f"rating: {name}", "points", False, limits["rating"]))
            out.append(dataclasses.replace(a, nonparametric=rank_test(cells)))
    return out
