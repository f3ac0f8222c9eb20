"""A small directed graph for the causal order of the derivation (no networkx on that path).

``bondleg equations`` of a closed chain spent 0.15-0.25 s importing networkx for three
operations on the graph of bond variables: its strongly connected components in causal
order (the algebraic loops), the subgraph of one loop, and one cycle of it at a time to
tear. :class:`DiGraph` does these with plain insertion-ordered dicts.

The loops are torn by the cycles found first, so the torn variables (and with them the
form of the derived equations) depend on the order of the search. Every order here is
the one networkx 3.x gives for the same graph built in the same way (nodes and
successors in insertion order; the components as networkx's non-recursive Tarjan with
Nuutila's refinement finds them; a subgraph listed in the order of the set of its nodes
when that set is less than half the graph, as networkx's filtered views do), so the
derived systems stay the same as before; ``tests/bondgraph/test_digraph.py`` checks
this against networkx on random graphs.
"""

from __future__ import annotations

__all__ = ["DiGraph", "bipartite_matching"]


class DiGraph:
    """Directed graph with nodes and successors in insertion order.

    Parameters
    ----------
    nodes : iterable, optional
        Nodes to add first, in order.
    """

    __slots__ = ("succ", "pred")

    def __init__(self, nodes=()):
        self.succ: dict = {}
        self.pred: dict = {}
        for n in nodes:
            self.add_node(n)

    def __iter__(self):
        return iter(self.succ)

    def __len__(self) -> int:
        return len(self.succ)

    def __contains__(self, n) -> bool:
        return n in self.succ

    def add_node(self, n) -> None:
        if n not in self.succ:
            self.succ[n] = {}
            self.pred[n] = {}

    def add_edge(self, u, v) -> None:
        """The edge ``u -> v`` (kept once however often it is added)."""
        self.add_node(u)
        self.add_node(v)
        self.succ[u][v] = None
        self.pred[v][u] = None

    def has_edge(self, u, v) -> bool:
        return u in self.succ and v in self.succ[u]

    def in_degree(self, n) -> int:
        return len(self.pred[n])

    def out_degree(self, n) -> int:
        return len(self.succ[n])

    def remove_node(self, n) -> None:
        for v in list(self.succ[n]):
            del self.pred[v][n]
        del self.succ[n]
        for u in list(self.pred[n]):
            del self.succ[u][n]
        del self.pred[n]

    def subgraph(self, nodes) -> DiGraph:
        """A new graph of `nodes` (a set) and the edges between them.

        Its nodes are listed in the order of the set when the set holds less than half
        of this graph's nodes, else in this graph's order (as networkx lists them).
        """
        chosen = set(n for n in nodes if n in self.succ)
        if 2 * len(chosen) < len(self.succ):
            order = [n for n in chosen if n in self.succ]
        else:
            order = [n for n in self.succ if n in chosen]
        sub = DiGraph(order)
        for u in order:
            for v in self.succ[u]:
                if v in chosen:
                    sub.add_edge(u, v)
        return sub

    # ------------------------------------------------------------------ algorithms
    def strongly_connected_components(self):
        """The strongly connected components (sets), each after every one it reaches.

        Tarjan's algorithm without recursion, with Nuutila's refinement (a node joins
        the stack of open components only when it is not the root of its own).
        """
        preorder: dict = {}
        lowlink: dict = {}
        found: set = set()
        open_nodes: list = []
        counter = 0
        pending = {v: iter(self.succ[v]) for v in self.succ}
        for source in self.succ:
            if source in found:
                continue
            stack = [source]
            while stack:
                v = stack[-1]
                if v not in preorder:
                    counter += 1
                    preorder[v] = counter
                descended = False
                for w in pending[v]:
                    if w not in preorder:
                        stack.append(w)
                        descended = True
                        break
                if descended:
                    continue
                low = preorder[v]
                for w in self.succ[v]:
                    if w not in found:
                        low = min(low, lowlink[w] if preorder[w] > preorder[v] else preorder[w])
                lowlink[v] = low
                stack.pop()
                if low == preorder[v]:
                    comp = {v}
                    while open_nodes and preorder[open_nodes[-1]] > preorder[v]:
                        comp.add(open_nodes.pop())
                    found.update(comp)
                    yield comp
                else:
                    open_nodes.append(v)

    def condensation_order(self) -> list:
        """The strongly connected components (sets) in a causal order: each after those
        with an edge into it (generation by generation of the graph of components)."""
        comps = list(self.strongly_connected_components())
        where = {}
        for i, comp in enumerate(comps):
            for n in comp:
                where[n] = i
        cg = DiGraph(range(len(comps)))  # the graph of components
        for u, nbrs in self.succ.items():
            for v in nbrs:
                if where[u] != where[v]:
                    cg.add_edge(where[u], where[v])
        return [comps[i] for i in cg.topological_order()]

    def find_cycle(self):
        """The nodes of the first cycle a depth-first search meets (a set), or None.

        The search starts from the nodes in order and follows the successors in order;
        the cycle is the stretch of the current path from the node an edge returns to.
        """
        explored: set = set()
        for start in self.succ:
            if start in explored:
                continue
            path = [start]
            on_path = {start}
            seen = {start}
            todo = [iter(self.succ[start])]
            while todo:
                w = next(todo[-1], _END)
                if w is _END:
                    todo.pop()
                    on_path.discard(path.pop())
                    continue
                if w in explored:
                    continue
                if w in on_path:
                    return set(path[path.index(w):])
                if w in seen:
                    continue
                seen.add(w)
                path.append(w)
                on_path.add(w)
                todo.append(iter(self.succ[w]))
            explored |= seen
        return None

    def topological_order(self) -> list:
        """The nodes in an order where every edge points forward (the graph must be acyclic)."""
        indegree = {v: len(p) for v, p in self.pred.items() if p}
        generation = [v for v, p in self.pred.items() if not p]
        order = []
        while generation:
            nxt = []
            for v in generation:
                for w in self.succ[v]:
                    indegree[w] -= 1
                    if indegree[w] == 0:
                        nxt.append(w)
                        del indegree[w]
            order.extend(generation)
            generation = nxt
        return order


_END = object()


def bipartite_matching(adjacency, n_cols: int) -> list:
    """A maximum matching of rows to columns (Hopcroft and Karp), as a list: the column
    of each row, or -1.

    `adjacency[i]` lists the columns of row ``i`` in increasing order. The search
    visits rows and columns in the order scipy's ``maximum_bipartite_matching`` does
    (breadth first from the unmatched rows in order, then from each of them a search
    that looks at all of a row's columns for a free one before going deeper through
    the last one it could), so that where several maximum matchings exist it returns
    the same one (the symbolic solves built on it keep their form).

    Parameters
    ----------
    adjacency : sequence of sequences of int
        Length n_rows.
    n_cols : int

    Returns
    -------
    list of int, length n_rows
    """
    n_rows = len(adjacency)
    free = n_rows  # the column side's "unmatched" marker, a row of its own
    inf = float("inf")
    col_of = [-1] * n_rows
    row_of = [free] * n_cols
    dist = [inf] * (n_rows + 1)
    parent = [0] * n_rows
    while True:
        queue = []
        for v in range(n_rows):
            dist[v] = 0 if col_of[v] < 0 else inf
            if col_of[v] < 0:
                queue.append(v)
        dist[free] = inf
        head = 0
        while head < len(queue):
            v = queue[head]
            head += 1
            if dist[v] < dist[free]:
                for u in adjacency[v]:
                    if dist[row_of[u]] == inf:
                        dist[row_of[u]] = dist[v] + 1
                        queue.append(row_of[u])
        if dist[free] == inf:
            break
        for w in range(n_rows):
            if col_of[w] >= 0:
                continue
            stack = [w]
            done = False
            while stack and not done:
                v = stack.pop()
                for u in adjacency[v]:
                    yu = row_of[u]
                    if dist[yu] != dist[v] + 1:
                        continue
                    if yu == free:  # an augmenting path: flip it back to w
                        done = True
                        while True:
                            dist[v] = inf
                            u_prev = col_of[v]
                            row_of[u] = v
                            col_of[v] = u
                            u = u_prev
                            if v == w:
                                break
                            v = parent[v]
                        break
                    stack.append(yu)
                    parent[yu] = v
    return col_of
