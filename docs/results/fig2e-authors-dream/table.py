import numpy as np, sys
from biodream import stats
for name, p in [("SPEC dream", "docs/results/fig2e/dreaming-no-awake-policy-gradient-model-frozen"), ("authors' dream", "docs/results/fig2e-authors-dream/dreaming-no-awake-policy-gradient-model-frozen")]:
    m = stats.load_metrics(p)
    r, e, d = m.reward, m.columns["entropy"], m.columns["dream_return"]
    print(name, "games", m.n_games)
    for a, b in ((50, 100), (1750, 2000), (2450, 2500), (3750, 4000)):
        if b <= m.n_games:
            fr = r[:, a:b].mean(1)
            print(f"  {a}-{b-1}: reward {fr.mean():+.3f} ± {fr.std(ddof=1)/np.sqrt(len(fr)):.3f}  entropy {e[:, a:b].mean():.2f}  dream {np.nanmean(d[:, a:b]):+.2f}")
    before, after = r[:, 1750:2000].mean(1), r[:, -250:].mean(1)
    from scipy.stats import wilcoxon
    if m.n_games >= 2250:
        print("  worse after freeze:", int((after < before).sum()), "of", len(after), " wilcoxon p", wilcoxon(before, after).pvalue)

# AUC (mean of 50-game blocks, games 50-4000), SPEC dream vs authors' dream
runs = {
    "SPEC dream": "docs/results/fig2e/dreaming-no-awake-policy-gradient-model-frozen",
    "authors' dream": "docs/results/fig2e-authors-dream/dreaming-no-awake-policy-gradient-model-frozen",
}
table = stats.summarize(runs)
print(stats.format_table(table))
