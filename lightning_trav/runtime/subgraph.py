"""The part of an ONNX graph that some of its outputs need (no torch).

onnxruntime runs every node of a graph whatever outputs ``run`` fetches, so a map that only needs
``traversability`` would pay for the goal branch (goal encoder and path head: 12 % of the
default network's multiply-adds, 19 % of its CPU time per tile, benchmarks/bench_deploy.py).
Dropping the nodes no requested output depends on leaves the same nodes, in the same order,
computing the kept outputs: their values are the full graph's.
"""

from __future__ import annotations

from collections.abc import Iterable

import onnx


def _subgraph_reads(node: onnx.NodeProto) -> set[str]:
    """Outer-scope names the node's subgraphs (If/Loop/Scan bodies) read."""
    reads: set[str] = set()
    for attr in node.attribute:
        for g in [attr.g] if attr.type == onnx.AttributeProto.GRAPH else list(attr.graphs):
            inner = {o for n in g.node for o in n.output} | {i.name for i in g.input} | {t.name for t in g.initializer}
            for n in g.node:
                reads.update(i for i in (*n.input, *_subgraph_reads(n)) if i and i not in inner)
    return reads


def keep_outputs(model: onnx.ModelProto, outputs: Iterable[str]) -> onnx.ModelProto:
    """``model`` with only ``outputs``: the nodes, inputs and initialisers they need, in place.

    Inputs no kept node reads are removed (a traversability-only graph has no ``start`` or
    ``goal``). Metadata and opsets are kept. ValueError names an output the graph does not have.
    """
    g = model.graph
    wanted = list(dict.fromkeys(outputs))
    have = [o.name for o in g.output]
    missing = [o for o in wanted if o not in have]
    if missing:
        raise ValueError(f"graph has no output(s) {missing} (outputs: {have})")
    need = set(wanted)
    keep_node = [False] * len(g.node)
    for k in range(len(g.node) - 1, -1, -1):  # a node's consumers come after it (ONNX graphs are sorted)
        node = g.node[k]
        if any(o in need for o in node.output):
            keep_node[k] = True
            need.update(i for i in node.input if i)
            need.update(_subgraph_reads(node))
    produced = {o for k, n in enumerate(g.node) if keep_node[k] for o in n.output}

    def prune(field, keep) -> None:
        # Deleted in place, last first: repeated protobuf fields do not take back detached messages.
        for k in [k for k, v in enumerate(field) if not keep(k, v)][::-1]:
            del field[k]

    prune(g.node, lambda k, _: keep_node[k])
    prune(g.output, lambda _, v: v.name in wanted)
    prune(g.input, lambda _, v: v.name in need)
    prune(g.initializer, lambda _, t: t.name in need)
    prune(g.value_info, lambda _, v: v.name in produced or v.name in need)
    return model


__all__ = ["keep_outputs"]
