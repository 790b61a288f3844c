"""The import rule of docs/architecture.md, checked on every import of src/atap (function-level too):
cli -> eval -> episode -> planning / grasping / perception -> geometry; sim only from eval / episode
and importing none of the method's packages; no import cycles; no module over 500 lines."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

SRC = Path(__file__).resolve().parents[1] / "src"
METHOD = {"perception", "planning", "grasping", "geometry"}
UPPER = {"sim", "eval", "episode", "cli"}


def _modules() -> dict[str, Path]:
    mods = {}
    for p in (SRC / "atap").rglob("*.py"):
        name = ".".join(p.relative_to(SRC).with_suffix("").parts)
        mods[name.removesuffix(".__init__")] = p
    return mods


def _edges(mods: dict[str, Path]) -> set[tuple[str, str]]:
    """(importer, imported) pairs between atap modules, from every Import / ImportFrom node."""
    edges = set()
    for m, p in mods.items():
        for node in ast.walk(ast.parse(p.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            edges |= {(m, t) for t in targets if t in mods and t != m}
    return edges


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def layer_violations(edges: set[tuple[str, str]]) -> set[tuple[str, str]]:
    """The edges that break the rule."""
    bad = set()
    for a, b in edges:
        la, lb = _layer(a), _layer(b)
        if (la in METHOD and lb in UPPER) or (la == "sim" and lb in METHOD - {"geometry"} | UPPER - {"sim"}) \
                or (la == "episode" and lb in {"eval", "cli"}) or (la == "eval" and lb == "cli") \
                or (la == "geometry" and lb in METHOD - {"geometry"}):
            bad.add((a, b))
    return bad


@pytest.fixture(scope="module")
def graph():
    mods = _modules()
    return mods, _edges(mods)


def test_imports_follow_the_layer_rule(graph):
    _, edges = graph
    bad = layer_violations(edges)
    assert bad == set(), f"imports against the layer rule: {sorted(bad)}"


def test_the_rule_catches_an_upward_import():
    assert layer_violations({("atap.grasping.ranking", "atap.sim.world")}) == {("atap.grasping.ranking", "atap.sim.world")}
    assert layer_violations({("atap.geometry.camera", "atap.perception.cloud")})
    assert not layer_violations({("atap.eval.bench", "atap.sim.scenes"), ("atap.episode.session", "atap.grasping.ranking")})


def test_no_import_cycles(graph):
    mods, edges = graph
    names = sorted(mods)
    idx = {m: i for i, m in enumerate(names)}
    a, b = zip(*[(idx[x], idx[y]) for x, y in edges])
    adj = coo_matrix((np.ones(len(a)), (a, b)), shape=(len(names), len(names)))
    _, label = connected_components(adj, directed=True, connection="strong")
    cycles = [[m for m, lab in zip(names, label) if lab == c] for c in np.unique(label) if (label == c).sum() > 1]
    assert cycles == []


def test_no_module_over_500_lines(graph):
    mods, _ = graph
    big = {m: n for m, p in mods.items() if (n := len(p.read_text().splitlines())) > 500}
    assert big == {}
