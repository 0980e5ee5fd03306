"""Which law is better, analysed by driver (``race report``).

Each measure — lap time + penalties (lower is better) and every rating (higher is better) —
is modelled with the law as fixed effect and the driver as random effect: statsmodels
MixedLM, ``value ~ C(law)`` with a random intercept per driver, fitted by REML. Differences
between laws come with 95 % confidence intervals (Wald, from the fixed effects' covariance)
in the measure's units. With too few drivers for a random effect (fewer than
``MIN_DRIVERS_MIXED``), or when the fit does not converge, paired within-driver comparisons
run instead (each driver's mean per law; t interval of the paired differences), and the
report says which ran and why. One driver alone (the automatic driver) is paired by lap:
lap k of every law was driven with the same draw of its steering noise. People and the
automatic driver are never pooled: each is analysed on their own.

A difference counts only as large as it matters: each measure has a smallest difference of
interest (SESOI). The words "faster" / "better" are used only when the CI excludes zero *and*
the SESOI (it lies wholly beyond it); "equivalent" when it lies wholly within +-SESOI;
otherwise the data do not decide. The intervals are not adjusted for the several pairs
compared. Ratings also get the non-parametric check: Friedman's test over the drivers who
rated every law (Wilcoxon's signed-rank test for two laws).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy import stats

from hstv_hil.race.campaign import CRITERIA, Campaign

MIN_DRIVERS_MIXED = 4
#: Smallest differences of interest, in each measure's units (``race report --sesoi``).
DEFAULT_SESOI = {"score_s": 0.2, "rating": 1.0}


@dataclass(frozen=True)
class Contrast:
    a: str
    b: str
    diff: float  # a - b
    low: float  # 95 % CI
    high: float
    verdict: str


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
    method: str  # "mixed model" | "paired by driver" | "paired by lap" | "none"
    why: str
    means: dict[str, float]  # model-based (or raw) mean per law
    contrasts: list[Contrast]
    drivers: int
    nonparametric: str = ""  # ratings: Friedman / Wilcoxon
    fit: dict[str, float] = field(default_factory=dict)  # mixed model: variances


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


Cells = dict[str, dict[str, list[float]]]  # driver -> law -> values


def complete(cells: Cells) -> tuple[list[str], list[str]]:
    """The laws seen, and the drivers with values for every one of them."""
    laws = sorted({law for per in cells.values() for law in per})
    return laws, sorted(d for d, per in cells.items() if all(per.get(law) for law in laws))


def analyse(cells: Cells, measure: Measure, paired_by_lap: bool = False) -> MeasureAnalysis:
    laws, drivers = complete(cells)
    if len(laws) < 2 or not drivers:
        why = "fewer than two laws" if len(laws) < 2 else "no driver has data for every law"
        return MeasureAnalysis(measure, "none", why, {}, [], 0)
    if len(drivers) == 1:
        if not paired_by_lap:
            return MeasureAnalysis(measure, "none", "one driver: nothing to generalise", {}, [], 1)
        why = "one driver: lap k of every law had the same draw of its steering noise"
        return _paired(cells[drivers[0]], laws, measure, "paired by lap", why, 1)
    if len(drivers) >= MIN_DRIVERS_MIXED:
        fitted = _mixed(cells, drivers, laws, measure)
        if fitted is not None:
            return fitted
        why = "the mixed model did not converge"
    else:
        why = f"{len(drivers)} drivers: too few for a random effect (need {MIN_DRIVERS_MIXED})"
    means = {d: {law: float(np.mean(cells[d][law])) for law in laws} for d in drivers}
    by_law = {law: [means[d][law] for d in drivers] for law in laws}
    return _paired(by_law, laws, measure, "paired by driver", why, len(drivers))


def _paired(
    values: Mapping[str, list[float]],
    laws: list[str],
    measure: Measure,
    method: str,
    why: str,
    drivers: int,
) -> MeasureAnalysis:
    n = min(len(values[law]) for law in laws)
    contrasts = []
    for a, b in itertools.combinations(laws, 2):
        d = np.asarray(values[a][:n]) - np.asarray(values[b][:n])
        mean = float(d.mean())
        if n < 2:
            low = high = math.nan
        else:
            half = float(stats.t.ppf(0.975, n - 1)) * float(np.std(d, ddof=1)) / math.sqrt(n)
            low, high = mean - half, mean + half
        contrasts.append(Contrast(a, b, mean, low, high, measure.words(a, b, low, high)))
    means = {law: float(np.mean(values[law][:n])) for law in laws}
    return MeasureAnalysis(measure, method, why, means, contrasts, drivers)


def _mixed(
    cells: Cells, drivers: list[str], laws: list[str], measure: Measure
) -> MeasureAnalysis | None:
    from statsmodels.regression.mixed_linear_model import MixedLM  # heavy: only when needed
    from statsmodels.tools.sm_exceptions import ConvergenceWarning

    rows = [(d, law, v) for d in drivers for law in laws for v in cells[d][law]]
    # treatment coding: an intercept (the first law's mean) and one column per other law
    exog = np.array([[1.0] + [float(law == other) for other in laws[1:]] for _, law, _ in rows])
    endog = np.array([v for _, _, v in rows])
    groups = np.array([drivers.index(d) for d, _, _ in rows])
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            result = MixedLM(endog, exog, groups).fit(reml=True)
        except (ConvergenceWarning, np.linalg.LinAlgError, ValueError):
            return None
    k = len(laws)
    beta = np.asarray(result.fe_params)
    cov = np.asarray(result.cov_params())[:k, :k]

    def vector(law: str) -> npt.NDArray[np.float64]:
        """The fixed-effect combination that is this law's mean."""
        v = np.zeros(k)
        v[0] = 1.0
        if law != laws[0]:
            v[laws.index(law)] = 1.0
        return v

    contrasts = []
    for a, b in itertools.combinations(laws, 2):
        c = vector(a) - vector(b)
        diff = float(c @ beta)
        se = math.sqrt(max(float(c @ cov @ c), 0.0))
        low, high = diff - 1.96 * se, diff + 1.96 * se
        contrasts.append(Contrast(a, b, diff, low, high, measure.words(a, b, low, high)))
    fit = {
        "driver_variance": float(np.asarray(result.cov_re)[0, 0]),
        "residual_variance": float(result.scale),
    }
    means = {law: float(vector(law) @ beta) for law in laws}
    why = f"{len(drivers)} drivers: law fixed, driver random (REML)"
    return MeasureAnalysis(measure, "mixed model", why, means, contrasts, len(drivers), fit=fit)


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
    """Lap time + penalties (every lap) and each rating (one value) by driver and law, of the
    people (``automatic`` False) or of the automatic driver(s); practice stints left out."""
    score: Cells = {}
    ratings: dict[str, Cells] = {c: {} for c in (*CRITERIA, "overall")}
    for st in campaign.stints():
        if campaign.is_automatic(st.driver) != automatic:
            continue
        if st.laps:
            score.setdefault(st.driver, {})[st.letter] = [lap.total_s for lap in st.laps]
        if st.rating is not None:
            for c in CRITERIA:
                ratings[c].setdefault(st.driver, {})[st.letter] = [float(getattr(st.rating, c))]
            ratings["overall"].setdefault(st.driver, {})[st.letter] = [st.rating.overall]
    return score, ratings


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
