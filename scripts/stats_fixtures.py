#!/usr/bin/env python3
"""Generate the reference fixtures for `bait_lab::stats`.

Writes long-format CSV data sets and the reference results computed with SciPy,
pingouin and statsmodels into ``crates/bait-lab/tests/fixtures/stats/``; the Rust
integration test ``crates/bait-lab/tests/stats_reference.rs`` compares against them.

Usage (from the repository root)::

    pip install scipy pingouin statsmodels pandas numpy
    python3 scripts/stats_fixtures.py

It also writes ``likert.csv``, ``participants.csv`` and ``reference.json`` of the
fixture study ``crates/bait-lab/tests/fixtures/study/`` (checked by
``crates/bait-lab/tests/study_analyze.rs``). That folder's records (``config.toml``,
``<condition>/{episodes,steps}.csv``) come from ``bait run`` and are committed; to
regenerate them::

    printf '[experiment]\nsteps = 4\n' > /tmp/fx.toml
    for c in bait-trust bait-infl bait-adapt; do
      bait run --controller $c --trials 6 --episodes 2 --config /tmp/fx.toml --out /tmp/fx/$c
    done
    # copy /tmp/fx/<c>/{episodes,steps}.csv and one config.toml into the fixture folder

Everything is deterministic (fixed NumPy seeds). The library versions used are
recorded in ``manifest.json`` because reference values (notably SciPy's Wilcoxon
exact/permutation/asymptotic switch) depend on them.

Reference sources:

* repeated-measures ANOVA: ``pingouin.rm_anova(correction=True, detailed=True,
  effsize="np2")``; F and p cross-checked against ``statsmodels`` ``AnovaRM``.
* paired t-tests: ``scipy.stats.ttest_rel`` for every pair of conditions (first
  appearance order), Bonferroni by hand; cross-checked against
  ``pingouin.pairwise_tests(padjust="bonf")``.
* Friedman: ``scipy.stats.friedmanchisquare``.
* Wilcoxon signed-rank: ``scipy.stats.wilcoxon`` defaults (two-sided,
  ``zero_method="wilcox"``, ``correction=False``, ``method="auto"``); the method
  SciPy picked is recorded and checked by re-running SciPy with that method forced.
"""

from __future__ import annotations

import io
import itertools
import json
import math
import sys
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd
import pingouin as pg
import scipy
import scipy.stats as st
import statsmodels
from statsmodels.stats.anova import AnovaRM

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "crates" / "bait-lab" / "tests" / "fixtures" / "stats"


# --------------------------------------------------------------------------- helpers


def close(a: float, b: float, rel: float = 1e-9, abs_: float = 1e-12) -> bool:
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


def check(cond: bool, what: str) -> None:
    if not cond:
        sys.exit(f"cross-check failed: {what}")


def wilcoxon_method(d: np.ndarray) -> str:
    """The method `scipy.stats.wilcoxon(method="auto")` uses (SciPy >= 1.15 rule).

    n counts *all* differences, zeros included; ties are among the |d| of the
    non-zero differences.
    """
    n = d.size
    nz = d[d != 0]
    has_zeros = nz.size < n
    has_ties = np.unique(np.abs(nz)).size < nz.size
    if n > 50:
        return "asymptotic"
    if not (has_ties or has_zeros):
        return "exact"
    if n <= 13:
        return "permutation"
    return "asymptotic"


def wilcoxon_ref(x: np.ndarray, y: np.ndarray) -> dict:
    res = st.wilcoxon(x, y)
    method = wilcoxon_method(x - y)
    forced = st.PermutationMethod() if method == "permutation" else method
    res_forced = st.wilcoxon(x, y, method=forced)
    check(
        float(res.statistic) == float(res_forced.statistic)
        and float(res.pvalue) == float(res_forced.pvalue),
        f"scipy auto method is not {method!r}",
    )
    return {
        "statistic": float(res.statistic),
        "p": float(res.pvalue),
        "method": method,
        "n_nonzero": int(np.count_nonzero(x - y)),
    }


def to_long(values: np.ndarray, subjects: list[str], conditions: list[str]) -> pd.DataFrame:
    rows = [
        (s, c, float(values[i, j]))
        for i, s in enumerate(subjects)
        for j, c in enumerate(conditions)
    ]
    return pd.DataFrame(rows, columns=["subject", "condition", "value"])


def wide(df: pd.DataFrame, subjects: list[str], conditions: list[str]) -> np.ndarray:
    piv = df.pivot(index="subject", columns="condition", values="value")
    return piv.loc[subjects, conditions].to_numpy(dtype=float)


def table_reference(df: pd.DataFrame) -> dict:
    subjects = list(pd.unique(df["subject"]))
    conditions = list(pd.unique(df["condition"]))
    x = wide(df, subjects, conditions)
    k = len(conditions)
    ref: dict = {"subjects": subjects, "conditions": conditions}

    # ---- repeated-measures ANOVA (pingouin), cross-checked with statsmodels
    aov = pg.rm_anova(
        data=df,
        dv="value",
        within="condition",
        subject="subject",
        correction=True,
        detailed=True,
        effsize="np2",
    )
    row = aov.iloc[0]
    eps = float(row["eps"])
    df1, df2 = float(row["DF"]), float(aov.iloc[1]["DF"])
    # pingouin omits p_GG_corr for k = 2 (epsilon is 1; the corrected p is the uncorrected one)
    p_gg = float(row["p_GG_corr"]) if "p_GG_corr" in aov.columns else float(row["p_unc"])
    ref["rm_anova"] = {
        "ss_condition": float(row["SS"]),
        "ss_error": float(aov.iloc[1]["SS"]),
        "f": float(row["F"]),
        "df1": df1,
        "df2": df2,
        "p": float(row["p_unc"]),
        "partial_eta_sq": float(row["np2"]),
        "epsilon_gg": eps,
        "p_gg": p_gg,
        "df1_gg": max(df1 * eps, 1.0),
        "df2_gg": max(df2 * eps, 1.0),
    }
    sm = AnovaRM(df, depvar="value", subject="subject", within=["condition"]).fit().anova_table
    sm_f, sm_p = float(sm["F Value"].iloc[0]), float(sm["Pr > F"].iloc[0])
    check(close(sm_f, ref["rm_anova"]["f"]), "statsmodels F vs pingouin F")
    check(close(sm_p, ref["rm_anova"]["p"], abs_=1e-15), "statsmodels p vs pingouin p")
    ref["rm_anova"]["statsmodels_f"] = sm_f
    ref["rm_anova"]["statsmodels_p"] = sm_p

    # ---- pairwise paired t-tests (scipy), cross-checked with pingouin
    pairs = list(combinations(range(k), 2))
    m = len(pairs)
    pw = pg.pairwise_tests(
        data=df, dv="value", within="condition", subject="subject", padjust="bonf"
    )
    pw_np = pg.pairwise_tests(
        data=df,
        dv="value",
        within="condition",
        subject="subject",
        padjust="bonf",
        parametric=False,
    )
    ts, ws = [], []
    for i, j in pairs:
        a, b = conditions[i], conditions[j]
        r = st.ttest_rel(x[:, i], x[:, j])
        t, p = float(r.statistic), float(r.pvalue)
        ts.append({"a": a, "b": b, "t": t, "df": float(r.df), "p": p, "p_bonferroni": min(1.0, p * m)})
        # pingouin may order the pair either way round
        hit = pw[((pw["A"] == a) & (pw["B"] == b)) | ((pw["A"] == b) & (pw["B"] == a))].iloc[0]
        sign = 1.0 if hit["A"] == a else -1.0
        check(close(sign * float(hit["T"]), t), f"pingouin T for {a}-{b}")
        # with a single pair pingouin reports no corrected column (nothing to correct)
        p_corr = float(hit["p_corr"]) if "p_corr" in hit.index else float(hit["p_unc"])
        check(close(p_corr, min(1.0, p * m), abs_=1e-15), f"pingouin p_corr {a}-{b}")

        w = wilcoxon_ref(x[:, i], x[:, j])
        w.update({"a": a, "b": b, "p_bonferroni": min(1.0, w["p"] * m)})
        ws.append(w)
        hit = pw_np[
            ((pw_np["A"] == a) & (pw_np["B"] == b)) | ((pw_np["A"] == b) & (pw_np["B"] == a))
        ].iloc[0]
        # pingouin's pairwise Wilcoxon passes correction=True (continuity correction) to
        # SciPy, which only matters on the asymptotic path; the reference is SciPy's default.
        p_cc = float(st.wilcoxon(x[:, i], x[:, j], correction=True).pvalue)
        check(close(float(hit["p_unc"]), p_cc, abs_=1e-15), f"pingouin wilcoxon p {a}-{b}")
    ref["pairwise_t"] = ts
    ref["pairwise_wilcoxon"] = ws

    # ---- Friedman (scipy needs k >= 3)
    if k >= 3:
        r = st.friedmanchisquare(*[x[:, j] for j in range(k)])
        ref["friedman"] = {"chi2": float(r.statistic), "df": float(k - 1), "p": float(r.pvalue)}
    else:
        ref["friedman"] = None
    return ref


def write_table(name: str, df: pd.DataFrame, description: str) -> None:
    csv_name = f"{name}.csv"
    df.to_csv(OUT / csv_name, index=False, float_format="%.17g", lineterminator="\n")
    # reference values are computed from the CSV *as written*, so both sides parse the same text
    df_back = pd.read_csv(OUT / csv_name, dtype={"subject": str, "condition": str})
    ref = {"name": name, "description": description, "csv": csv_name}
    ref.update(table_reference(df_back))
    dump(OUT / f"{name}.json", ref)


def write_pair(name: str, x: np.ndarray, y: np.ndarray, description: str) -> None:
    ref = {
        "name": name,
        "description": description,
        "x": [float(v) for v in x],
        "y": [float(v) for v in y],
    }
    ref["wilcoxon"] = wilcoxon_ref(x, y)
    r = st.ttest_rel(x, y)
    ref["ttest_rel"] = {"t": float(r.statistic), "df": float(r.df), "p": float(r.pvalue)}
    dump(OUT / f"{name}.json", ref)


def dump(path: Path, obj: dict) -> None:
    with io.open(path, "w", encoding="utf-8", newline="\n") as fh:
        json.dump(obj, fh, indent=1, allow_nan=False)
        fh.write("\n")


def subject_ids(n: int) -> list[str]:
    return [f"s{i:02d}" for i in range(1, n + 1)]


# --------------------------------------------------------------------------- study fixture

STUDY = ROOT / "crates" / "bait-lab" / "tests" / "fixtures" / "study"
STUDY_CONDITIONS = ["bait-trust", "bait-infl", "bait-adapt"]
LIKERT_ITEMS = ["comfort", "discomfort", "trust", "anticipation"]


def pairwise_wilcoxon_ref(x: np.ndarray, conditions: list[str]) -> list[dict]:
    pairs = list(combinations(range(len(conditions)), 2))
    out = []
    for i, j in pairs:
        w = wilcoxon_ref(x[:, i], x[:, j])
        w.update({"a": conditions[i], "b": conditions[j], "p_bonferroni": min(1.0, w["p"] * len(pairs))})
        out.append(w)
    return out


def friedman_ref(x: np.ndarray) -> dict:
    r = st.friedmanchisquare(*[x[:, j] for j in range(x.shape[1])])
    return {"chi2": float(r.statistic), "df": float(x.shape[1] - 1), "p": float(r.pvalue)}


def study_fixture() -> None:
    """Likert ratings and counterbalanced orders for the 6-participant fixture study, and the
    SciPy reference of `bait study analyze` on it (lane progress totals from the committed
    episodes.csv; Likert with discomfort reverse-coded; Spearman of comfort and reverse-coded
    discomfort over every participant x condition)."""
    participants = list(range(6))
    orders = list(itertools.permutations(STUDY_CONDITIONS))
    rng = np.random.default_rng(613)
    centre = {
        "comfort": [5.0, 2.5, 4.0],
        "discomfort": [3.0, 5.0, 4.5],
        "trust": [5.0, 2.0, 3.5],
        "anticipation": [6.0, 4.0, 4.0],
    }
    ratings = {
        item: np.clip(np.rint(np.array(c) + rng.normal(0, 1.1, size=(6, 3))), 1, 7)
        for item, c in centre.items()
    }
    with io.open(STUDY / "participants.csv", "w", encoding="utf-8", newline="\n") as fh:
        fh.write("participant,order,age\n")
        for p in participants:
            fh.write(f"{p},{';'.join(orders[p % len(orders)])},{25 + p}\n")
    with io.open(STUDY / "likert.csv", "w", encoding="utf-8", newline="\n") as fh:
        fh.write("participant,condition,order,item,value\n")
        for p in participants:
            for k, c in enumerate(orders[p % len(orders)]):
                j = STUDY_CONDITIONS.index(c)
                for item in LIKERT_ITEMS:
                    v = int(ratings[item][p, j])
                    fh.write(f"{p},{c},{k + 1},{item},{v}\n")
                    if item == "discomfort":
                        fh.write(f"{p},{c},{k + 1},discomfort_reversed,{8 - v}\n")

    # lane progress totals from the records as committed
    totals = np.zeros((6, 3))
    for j, c in enumerate(STUDY_CONDITIONS):
        ep = pd.read_csv(STUDY / c / "episodes.csv")
        for p in participants:
            totals[p, j] = float(ep[ep["trial"] == p]["lane_progress"].sum())
    ref: dict = {
        "conditions": STUDY_CONDITIONS,
        "lane_progress": {
            "totals": totals.tolist(),
            "friedman": friedman_ref(totals),
            "wilcoxon": pairwise_wilcoxon_ref(totals, STUDY_CONDITIONS),
        },
        "likert": {},
    }
    # read the ratings back as written
    lk = pd.read_csv(STUDY / "likert.csv")
    analysed = {}
    for item in LIKERT_ITEMS:
        x = np.zeros((6, 3))
        for p in participants:
            for j, c in enumerate(STUDY_CONDITIONS):
                v = lk[(lk["participant"] == p) & (lk["condition"] == c) & (lk["item"] == item)]["value"]
                x[p, j] = float(v.iloc[0])
        if item == "discomfort":
            x = 8.0 - x
        analysed[item] = x
        ref["likert"][item] = {
            "median": {c: float(np.median(x[:, j])) for j, c in enumerate(STUDY_CONDITIONS)},
            "friedman": friedman_ref(x),
            "wilcoxon": pairwise_wilcoxon_ref(x, STUDY_CONDITIONS),
        }
    r = st.spearmanr(analysed["comfort"].ravel(), analysed["discomfort"].ravel())
    ref["spearman_comfort_discomfort"] = {"rho": float(r.statistic), "p": float(r.pvalue), "n": 18}
    dump(STUDY / "reference.json", ref)


# --------------------------------------------------------------------------- data sets


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    tables, pairs = [], []

    # 1. Lane progress of five controllers, 30 trials: distinct means, subject effect and
    #    condition-dependent spread (so sphericity is violated and epsilon < 1).
    #    Rows are shuffled and an extra column is present: the reader must use first
    #    appearance order and ignore unknown columns.
    rng = np.random.default_rng(20240611)
    conds = ["bait", "mpc", "pid", "greedy", "random_walk"]
    means = np.array([42.0, 39.5, 37.0, 38.2, 30.0])
    sds = np.array([1.5, 2.0, 3.0, 2.5, 6.0])
    n = 30
    subj = subject_ids(n)
    base = rng.normal(0.0, 4.0, size=(n, 1))
    vals = means + base + rng.normal(0.0, 1.0, size=(n, 5)) * sds
    df = to_long(vals, subj, conds)
    df.insert(0, "trial_seed", rng.integers(0, 10_000, size=len(df)))
    df = df[["trial_seed", "value", "condition", "subject"]].sample(frac=1.0, random_state=7)
    df = df.reset_index(drop=True)
    write_table("lane_progress_30x5", df, "30 subjects x 5 controllers, shuffled rows, extra column")
    tables.append("lane_progress_30x5")

    # 2. Small design: 8 subjects x 3 conditions.
    rng = np.random.default_rng(8)
    vals = np.array([1.0, 1.4, 2.1]) + rng.normal(0, 0.5, size=(8, 1)) + rng.normal(0, 0.6, (8, 3))
    write_table("small_8x3", to_long(vals, subject_ids(8), ["A", "B", "C"]), "8 x 3 continuous")
    tables.append("small_8x3")

    # 3. Likert-like integer ratings 1..7, 30 x 3: ties within subjects (Friedman tie
    #    correction), zero and tied differences (Wilcoxon asymptotic with tie correction).
    rng = np.random.default_rng(1234)
    latent = np.array([3.6, 4.4, 5.0]) + rng.normal(0, 1.0, size=(30, 1)) + rng.normal(0, 1.0, (30, 3))
    vals = np.clip(np.rint(latent), 1, 7)
    write_table(
        "likert_30x3",
        to_long(vals, subject_ids(30), ["low", "mid", "high"]),
        "30 x 3 integer ratings 1-7 with ties",
    )
    tables.append("likert_30x3")

    # 4. Likert-like 10 x 4: small n with ties and zeros -> SciPy's permutation path.
    rng = np.random.default_rng(77)
    latent = np.array([3.0, 3.5, 4.5, 4.0]) + rng.normal(0, 1.0, size=(10, 1)) + rng.normal(0, 1.2, (10, 4))
    vals = np.clip(np.rint(latent), 1, 7)
    write_table(
        "likert_10x4",
        to_long(vals, subject_ids(10), ["w", "x", "y", "z"]),
        "10 x 4 integer ratings with ties (Wilcoxon permutation path)",
    )
    tables.append("likert_10x4")

    # 5. Two conditions only (epsilon = 1, no Friedman).
    rng = np.random.default_rng(2)
    vals = np.array([10.0, 10.8]) + rng.normal(0, 2.0, size=(12, 1)) + rng.normal(0, 1.0, (12, 2))
    write_table("two_conditions_12x2", to_long(vals, subject_ids(12), ["off", "on"]), "12 x 2")
    tables.append("two_conditions_12x2")

    # Wilcoxon pairs
    rng = np.random.default_rng(9)
    x = rng.normal(1.0, 1.0, 9)
    y = rng.normal(0.0, 1.0, 9)
    write_pair("wilcoxon_exact_n9", x, y, "n = 9, continuous, no ties: exact distribution")
    pairs.append("wilcoxon_exact_n9")

    x = np.array([0.1, 0.9, -0.3, 2.2, 1.5, -0.8, 0.45, 1.05, 3.0, -0.05, 0.7, 1.8])
    y = np.zeros_like(x)
    write_pair("wilcoxon_exact_n12_vs_zero", x, y, "n = 12 vs zero, exact")
    pairs.append("wilcoxon_exact_n12_vs_zero")

    rng = np.random.default_rng(50)
    x = rng.normal(0.3, 1.0, 50)
    y = rng.normal(0.0, 1.0, 50)
    write_pair("wilcoxon_exact_n50", x, y, "n = 50, no ties: still exact")
    pairs.append("wilcoxon_exact_n50")

    rng = np.random.default_rng(51)
    x = rng.normal(0.3, 1.0, 51)
    y = rng.normal(0.0, 1.0, 51)
    write_pair("wilcoxon_normal_n51", x, y, "n = 51, no ties: asymptotic")
    pairs.append("wilcoxon_normal_n51")

    rng = np.random.default_rng(60)
    x = rng.integers(1, 8, 60).astype(float)
    y = np.clip(x + rng.integers(-2, 4, 60), 1, 7).astype(float)
    write_pair("wilcoxon_ties_n60", x, y, "n = 60 integers: ties and zeros, asymptotic")
    pairs.append("wilcoxon_ties_n60")

    rng = np.random.default_rng(11)
    x = rng.integers(1, 6, 11).astype(float)
    y = rng.integers(1, 6, 11).astype(float)
    write_pair("wilcoxon_ties_n11", x, y, "n = 11 integers: ties/zeros, permutation")
    pairs.append("wilcoxon_ties_n11")

    x = np.array([1.0, 2.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0])
    y = np.array([0.0, 0.0, 0.0, 0.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 13.0, 0.0])
    write_pair("wilcoxon_ties_n15", x, y, "n = 15 with a zero and ties: asymptotic")
    pairs.append("wilcoxon_ties_n15")

    manifest = {
        "generator": "scripts/stats_fixtures.py",
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "pandas": pd.__version__,
        "scipy": scipy.__version__,
        "pingouin": pg.__version__,
        "statsmodels": statsmodels.__version__,
        "tables": tables,
        "pairs": pairs,
    }
    dump(OUT / "manifest.json", manifest)
    study_fixture()
    print(f"wrote {len(tables)} tables and {len(pairs)} pairs to {OUT.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
