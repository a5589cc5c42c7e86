"""Looking inside trained runs and the code: ``biodream diagnose`` (what a dream teaches,
:mod:`~biodream.diagnostics.dream_effect`; the counterfactual instrument), ``biodream dream``
(:mod:`~biodream.diagnostics.dream_viewer`), ``biodream bench`` and the package's import
graph."""
