"""The package's shape: packages by layer, imports one way, no cycle."""

import ast

from biodream.diagnostics import importgraph


def test_cycles_are_found_in_a_graph_that_has_one():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert importgraph.cycles(g) == [["a", "b", "c"]]
    assert importgraph.cycles({"a": {"b"}, "b": set()}) == []


def test_the_package_has_no_import_cycle():
    g = importgraph.graph()
    assert "biodream.core.phases" in g and "biodream.core.networks" in g["biodream.core.phases"]
    assert importgraph.cycles(g) == []


def test_function_level_imports_are_seen():
    # experiments imports figures at the top; figures reads panels, never experiments
    g = importgraph.graph()
    assert "biodream.experiments.figures" in g["biodream.experiments.runner"]
    assert "biodream.experiments.runner" not in g["biodream.experiments.figures"]
    assert (
        "biodream.run.training" in g["biodream.experiments.parallel"]
    )  # an import inside a function


def test_imports_follow_the_layers():
    g = importgraph.graph()
    assert importgraph.layer_violations(g) == []
    # the check can fail: the core importing the run layer is refused
    bad = {**g, "biodream.core.phases": g["biodream.core.phases"] | {"biodream.run.training"}}
    assert importgraph.layer_violations(bad) == ["biodream.core.phases -> biodream.run.training"]


def test_the_top_level_shows_the_layers():
    """At most 12 entries at src/biodream's top level, each a layer or the package's own."""
    top = sorted(p.name for p in importgraph.PACKAGE.iterdir() if p.name != "__pycache__")
    assert len(top) <= 12, top
    layers = {name for name in importgraph.LAYERS if (importgraph.PACKAGE / name).is_dir()}
    assert layers == {
        "worlds",
        "core",
        "variants",
        "run",
        "interop",
        "diagnostics",
        "experiments",
        "cli",
    }


def long_or_wide(source: str, max_lines: int = 80, max_params: int = 10) -> list[str]:
    """``name (lines, parameters)`` of each function in ``source`` over either bound
    (``self``/``cls`` not counted, ``*args``/``**kw`` counted one each)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            a = node.args
            params = [*a.posonlyargs, *a.args, *a.kwonlyargs, a.vararg, a.kwarg]
            n = sum(p is not None for p in params)
            if a.args and a.args[0].arg in ("self", "cls"):
                n -= 1
            lines = node.end_lineno - node.lineno + 1
            if lines > max_lines or n > max_params:
                out.append(f"{node.name} ({lines} lines, {n} parameters)")
    return out


def test_no_function_is_over_80_lines_or_10_parameters():
    found = [
        f"{p.relative_to(importgraph.PACKAGE)}: {f}"
        for p in sorted(importgraph.PACKAGE.rglob("*.py"))
        for f in long_or_wide(p.read_text())
    ]
    assert found == []
    # the check can fail
    wide = "def f(a, b, c, d, e, f, g, h, i, j, *, k):\n    pass\n"
    assert long_or_wide(wide) == ["f (2 lines, 11 parameters)"]
    assert long_or_wide("def g():\n" + "    x = 1\n" * 80) == ["g (81 lines, 0 parameters)"]


def test_the_flat_names_of_0_1_import_as_the_same_modules():
    import importlib

    import biodream

    for old, new in biodream.MOVED.items():
        assert importlib.import_module(f"biodream.{old}") is importlib.import_module(
            f"biodream.{new}"
        ), old
    from biodream import stats  # as the committed study scripts write it

    assert stats is importlib.import_module("biodream.experiments.curve_stats")
    from biodream.panels import LEARNER_BEST, PANELS, Panel  # the registry lends them

    assert "fig2c" in PANELS and isinstance(PANELS["fig2c"], Panel) and LEARNER_BEST


def test_the_flat_experiments_name_still_lends_the_runner():
    import biodream.experiments as flat
    from biodream.experiments import runner

    assert flat.run_panels is runner.run_panels and flat.reproduce is runner.reproduce
    try:
        flat.not_a_runner_name  # noqa: B018
    except AttributeError:
        pass
    else:
        raise AssertionError("an unknown name must not resolve")
