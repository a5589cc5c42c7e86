"""The package's shape: no module imports one that imports it back (issue 14)."""

from biodream import importgraph


def test_cycles_are_found_in_a_graph_that_has_one():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert importgraph.cycles(g) == [["a", "b", "c"]]
    assert importgraph.cycles({"a": {"b"}, "b": set()}) == []


def test_the_package_has_no_import_cycle():
    g = importgraph.graph()
    assert "biodream.phases" in g and "biodream.networks" in g["biodream.phases"]
    assert importgraph.cycles(g) == []


def test_function_level_imports_are_seen():
    # experiments imports figures at the top; figures reads panels, never experiments
    g = importgraph.graph()
    assert "biodream.figures" in g["biodream.experiments"]
    assert "biodream.experiments" not in g["biodream.figures"]
    assert "biodream.training" in g["biodream.parallel"]  # an import inside a function
