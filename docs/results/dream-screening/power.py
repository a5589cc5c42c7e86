"""How sensitive is the confirmation (30 against 30 realizations)? Written before any of
its results were read. A normal model of the per-realization AUC with the screening's
spreads (s.d. = s.e.m. x sqrt(10), docs/results/dream-variants/contrasts.txt and
dream-screening/explore-replay-10): the probability that the one-sided Mann-Whitney p falls
below 0.0125 (Holm's first step over 4 pairs) and below 0.05 (its last), for a true shift
of the AUC, alone and together with an observed mean shift >= 0.2 (the rest of the "pays"
rule). The screening ran 1000 games and the confirmation runs 2000, so the spreads may
differ; the 10 replays' spread comes from a bimodal sample (4 wins, 2 collapses), which a
normal model only roughly describes.

    python docs/results/dream-screening/power.py > docs/results/dream-screening/power.txt
"""

import numpy as np
from scipy.stats import mannwhitneyu

SD = {
    "no dreaming": 0.068 * 10**0.5,
    "10 short dreams of 5": 0.094 * 10**0.5,
    "reward baseline": 0.038 * 10**0.5,
    "10 replays (exploratory, for (b) 10 equal updates)": 0.274 * 10**0.5,
}
PAIRS = [
    ("10 short dreams of 5", "no dreaming"),
    ("reward baseline", "no dreaming"),
    ("10 short dreams of 5", "10 replays (exploratory, for (b) 10 equal updates)"),
]
N, DRAWS = 30, 4000
PAYS_SHIFT = 0.2


def power(shift: float, sa: float, sb: float, alpha: float, rng) -> tuple[float, float]:
    """P(p < alpha), and P(p < alpha and the observed mean shift >= 0.2): the second is
    the pre-registered "pays" against one control."""
    hits = pays = 0
    for _ in range(DRAWS):
        a, b = rng.normal(shift, sa, N), rng.normal(0.0, sb, N)
        low = mannwhitneyu(a, b, alternative="greater").pvalue < alpha
        hits += low
        pays += low and a.mean() - b.mean() >= PAYS_SHIFT
    return hits / DRAWS, pays / DRAWS


def main() -> None:
    rng = np.random.default_rng(0)
    print(
        f"{N} vs {N} realizations, {DRAWS} normal draws per cell; P(p < 0.0125) / P(p < 0.05);"
        f" in brackets the same with the observed mean shift >= {PAYS_SHIFT} as well"
    )
    for a, b in PAIRS:
        print(f"{a} (s.d. {SD[a]:.2f}) vs {b} (s.d. {SD[b]:.2f})")
        for shift in (0.2, 0.3, 0.5):
            (lo, lo_pays), (hi, hi_pays) = (
                power(shift, SD[a], SD[b], al, rng) for al in (0.0125, 0.05)
            )
            print(
                f"  true shift {shift:.1f}: {lo:.2f} / {hi:.2f}   [{lo_pays:.2f} / {hi_pays:.2f}]"
            )


if __name__ == "__main__":
    main()
