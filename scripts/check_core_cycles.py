#!/usr/bin/env python3
"""Fails on an import cycle among voxray-core's modules, and on over-long source files.

The graph: an edge `a -> b` for every `crate::b::...` path (in a `use` or written inline) in the
files of top-level module `a` (`src/a.rs` or `src/a/**.rs`); and, inside a folder module, an edge
between two of its files for every `crate::folder::file` or `super::file` path from one to the
other (`mod.rs`, which declares its files, is the folder's hub and takes no part; a file's calls
into its folder's `avx2.rs`, the dispatch from a portable loop to the kernel written beside it,
are not edges, while the kernels' own uses of their siblings' types are). Comments are ignored.
Exits 1 naming each cycle found (one path per strongly connected set of modules, and the set).

Usage: check_core_cycles.py [SRC_DIR] [--max-lines N --lines-root DIR]
  SRC_DIR defaults to crates/voxray-core/src. With --lines-root, every `*.rs` under
  DIR/*/src longer than N lines must say why in its first lines (a `//! Long because:` line).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

CRATE_PATH = re.compile(r"\bcrate::([a-z_][a-z0-9_]*)(?:::([a-z_][a-z0-9_]*))?")
SUPER_PATH = re.compile(r"\bsuper::([a-z_][a-z0-9_]*)")
LONG_REASON = "//! Long because:"


def strip_comments(text: str) -> str:
    """The code of a Rust file without its `//` comments (doc comments included) and block comments."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return "\n".join(line.split("//", 1)[0] if "//" in line else line for line in text.splitlines())


def module_graph(src: Path) -> dict[str, set[str]]:
    """Edges between top-level modules, and between the files of each folder module (`dir/file`)."""
    graph: dict[str, set[str]] = {}
    top = {p.stem for p in src.glob("*.rs") if p.name not in ("lib.rs", "main.rs")}
    top |= {p.name for p in src.iterdir() if p.is_dir()}
    for path in sorted(src.rglob("*.rs")):
        rel = path.relative_to(src)
        if rel.name in ("lib.rs", "main.rs") and len(rel.parts) == 1:
            continue
        module = rel.parts[0].removesuffix(".rs")
        code = strip_comments(path.read_text())
        graph.setdefault(module, set())
        for m in CRATE_PATH.finditer(code):
            target = m.group(1)
            if target in top and target != module:
                graph[module].add(target)
        if len(rel.parts) == 2 and rel.name != "mod.rs":
            folder, me = rel.parts[0], rel.stem
            siblings = {p.stem for p in (src / folder).glob("*.rs") if p.name != "mod.rs"}
            node = f"{folder}/{me}"
            graph.setdefault(node, set())
            targets = {m.group(2) for m in CRATE_PATH.finditer(code) if m.group(1) == folder and m.group(2)}
            targets |= {m.group(1) for m in SUPER_PATH.finditer(code)}
            for t in targets & siblings - {me, "avx2"}:
                graph[node].add(f"{folder}/{t}")
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected component of more than one node (Tarjan), as a path."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(cycle_in(graph, set(component)) + [f"(all of: {', '.join(sorted(component))})"])

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def cycle_in(graph: dict[str, set[str]], component: set[str]) -> list[str]:
    """A closed path through the component, from its first node (a breadth-first search back to it)."""
    start = min(component)
    parents: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph.get(v, ()) & component):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(parents[path[-1]])
                    return [start] + path[::-1][1:] + [start] if len(path) > 1 else [start, v, start]
                if w not in parents:
                    parents[w] = v
                    nxt.append(w)
        frontier = nxt
    return sorted(component)


def long_files(root: Path, max_lines: int) -> list[str]:
    """The `crates/*/src` files over `max_lines` lines whose first lines give no reason."""
    bad = []
    for path in sorted(root.glob("*/src/**/*.rs")):
        lines = path.read_text().splitlines()
        if len(lines) > max_lines and not any(line.startswith(LONG_REASON) for line in lines[:20]):
            bad.append(f"{path}: {len(lines)} lines (over {max_lines}; say why in a `{LONG_REASON}` line at the top)")
    return bad


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("src", nargs="?", default="crates/voxray-core/src", type=Path)
    parser.add_argument("--max-lines", type=int, default=800)
    parser.add_argument("--lines-root", type=Path, help="check the length of every file under DIR/*/src")
    args = parser.parse_args(argv)
    problems = [f"import cycle: {' -> '.join(c[:-1])} {c[-1]}" for c in cycles(module_graph(args.src))]
    if args.lines_root:
        problems += long_files(args.lines_root, args.max_lines)
    for p in problems:
        print(p, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
