"""bondgraph.digraph against networkx (the reference it replaces on the derivation path).

The derivation tears each algebraic loop at the cycles a search meets first, so the
torn variables depend on every order: the components in causal order, the nodes of a
loop's subgraph, the cycle found. The same random graphs, built the same way, must
give the same components in the same order, the same subgraph order and the same
tears with networkx and with DiGraph.
"""

import random

import networkx as nx
import numpy as np
import pytest
import sympy as sp

from bondgraph.digraph import DiGraph


def _tears_nx(dep, members):
    members = set(members)
    sub = dep.subgraph(members).copy()
    order = list(sub)
    tears = []
    while True:
        try:
            cyc = nx.find_cycle(sub)
        except nx.NetworkXNoCycle:
            break
        nodes = {u for u, _ in cyc}
        best = max(nodes, key=lambda v: (sub.in_degree(v) * sub.out_degree(v), str(v)))
        tears.append(best)
        sub.remove_node(best)
    return order, tears, list(nx.topological_sort(sub))


def _tears_own(dep, members):
    members = set(members)
    sub = dep.subgraph(members)
    order = list(sub)
    tears = []
    while True:
        nodes = sub.find_cycle()
        if nodes is None:
            break
        best = max(nodes, key=lambda v: (sub.in_degree(v) * sub.out_degree(v), str(v)))
        tears.append(best)
        sub.remove_node(best)
    return order, tears, sub.topological_order()


def _random_graph(rng, n, p, self_loops):
    nodes = [sp.Symbol(f"v{k}_{rng.randrange(1000)}") for k in range(n)]
    nodes = list(dict.fromkeys(nodes))
    preds = {v: {u for u in nodes if (u is not v or self_loops) and rng.random() < p}
             for v in nodes}
    return nodes, preds


@pytest.mark.parametrize("seed", range(40))
def test_same_components_subgraphs_and_tears_as_networkx(seed):
    rng = random.Random(seed)
    n = rng.choice([3, 6, 12, 30, 60])
    nodes, preds = _random_graph(rng, n, rng.choice([0.03, 0.08, 0.2]), seed % 3 == 0)
    ref = nx.DiGraph()
    ref.add_nodes_from(nodes)
    own = DiGraph(nodes)
    for v in nodes:
        for u in preds[v]:  # the same set, iterated in the same order
            ref.add_edge(u, v)
            own.add_edge(u, v)
    cond = nx.condensation(ref)
    ref_order = [cond.nodes[c]["members"] for c in nx.topological_sort(cond)]
    own_order = own.condensation_order()
    assert own_order == ref_order
    for a, b in zip(own_order, ref_order):
        assert list(a) == list(b)  # the same sets, iterated in the same order
    for members in own_order:
        assert _tears_own(own, members) == _tears_nx(ref, members)
    assert own.find_cycle() == (None if nx.is_directed_acyclic_graph(ref) else
                                {u for u, _ in nx.find_cycle(ref)})
    if nx.is_directed_acyclic_graph(ref):
        assert own.topological_order() == list(nx.topological_sort(ref))


def test_small_cases():
    g = DiGraph("abc")
    assert g.find_cycle() is None
    assert g.condensation_order() == [{"a"}, {"b"}, {"c"}]
    g.add_edge("a", "b")
    g.add_edge("b", "c")
    g.add_edge("c", "b")
    g.add_edge("a", "a")
    assert g.find_cycle() == {"b", "c"}  # a's successors in order: b first
    g.add_edge("a", "b")  # again: kept once, in its place
    assert list(g.succ["a"]) == ["b", "a"]
    assert g.condensation_order() == [{"a"}, {"b", "c"}]
    assert g.has_edge("a", "a") and not g.has_edge("b", "a")
    g.remove_node("a")
    assert g.find_cycle() == {"b", "c"}
    assert (g.in_degree("b"), g.out_degree("b")) == (1, 1)
    g.remove_node("c")
    assert g.topological_order() == ["b"]


def test_matching_is_scipys():
    """bipartite_matching returns the matching scipy.sparse.csgraph does (the block Cramer
    solve of mechanisms orders each block's columns by it)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    from bondgraph.digraph import bipartite_matching

    rng = np.random.default_rng(0)
    for t in range(600):
        m = int(rng.integers(1, 12))
        n = int(rng.integers(1, 12)) if t % 2 else m
        pattern = (rng.random((m, n)) < rng.choice([0.15, 0.3, 0.6])).astype(int)
        ref = maximum_bipartite_matching(csr_matrix(pattern), perm_type="column")
        got = bipartite_matching([np.flatnonzero(row).tolist() for row in pattern], n)
        assert got == [int(c) for c in ref]
