"""The stage graph: stages ordered by the tables they read and write.

Stage B depends on stage A when B reads a table A writes. The order is a topological sort that keeps
the declaration order among independent stages; a cycle or a table written by two stages is an error.
"""

from __future__ import annotations

from pipeline.stage import Stage

BOOKKEEPING = {"runs", "quarantine", "ingested_inputs"}


class Graph:
    def __init__(self, stages: list[type[Stage]]) -> None:
        writers: dict[str, str] = {}
        for s in stages:
            for t in s.outputs:
                if t in BOOKKEEPING:
                    continue
                if t in writers and writers[t] != s.name:
                    raise ValueError(f"table {t!r} is written by both {writers[t]!r} and {s.name!r}")
                writers[t] = s.name
        self.writers = writers
        by_name = {s.name: s for s in stages}
        if len(by_name) != len(stages):
            raise ValueError("two stages share a name")
        def reads(s: type[Stage]) -> tuple[str, ...]:
            # a stage consuming inbox kinds runs after whatever registers the inbox
            return tuple(s.inputs) + (("inbox_files",) if s.raw_kinds else ())

        deps = {s.name: {writers[t] for t in reads(s) if t in writers and writers[t] != s.name} for s in stages}
        order: list[str] = []
        done: set[str] = set()
        visiting: set[str] = set()

        def visit(n: str) -> None:
            if n in done:
                return
            if n in visiting:
                raise ValueError(f"stage graph has a cycle through {n!r}")
            visiting.add(n)
            for d in sorted(deps[n], key=lambda x: [s.name for s in stages].index(x)):
                visit(d)
            visiting.discard(n)
            done.add(n)
            order.append(n)

        for s in stages:
            visit(s.name)
        self.stages = [by_name[n] for n in order]
        self.deps = deps

    def names(self) -> list[str]:
        return [s.name for s in self.stages]

    def get(self, name: str) -> type[Stage]:
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(f"no stage {name!r}; stages: {', '.join(self.names())}")

    def upstream(self, name: str) -> set[str]:
        out: set[str] = set()
        todo = [name]
        while todo:
            n = todo.pop()
            for d in self.deps[n]:
                if d not in out:
                    out.add(d)
                    todo.append(d)
        return out

    def select(self, only: list[str] | None = None, until: str | None = None) -> list[type[Stage]]:
        """Stages to run: ``only`` those named, or everything up to and including ``until``.

        A stage named in ``only`` that consumes inbox entries (``raw_kinds``) brings the stage that
        registers the inbox (the writer of ``inbox_files``) with it: right after ``robosaber add``,
        ``--only ingest_maps`` must see what was added, and registering the inbox is cheap."""
        if only:
            for n in only:
                self.get(n)
            keep = set(only)
            scanner = self.writers.get("inbox_files")
            if scanner and any(self.get(n).raw_kinds for n in only):
                keep.add(scanner)
            return [s for s in self.stages if s.name in keep]
        if until:
            self.get(until)
            keep = self.upstream(until) | {until}
            return [s for s in self.stages if s.name in keep]
        return list(self.stages)


def default_graph() -> Graph:
    """The project's stage graph (every stage module under ``stages/``)."""
    from stages import ALL_STAGES

    return Graph(list(ALL_STAGES))


def stage_config(name: str, stages_section: dict) -> "object":
    """The typed config of stage ``name`` from a resolved config's ``stages`` section (its defaults
    where the section has no entry), validated by the stage's own ``Config`` model.

    Commands that run a stage's library code in-process (``robosaber playtest``) take the stage's
    options through this, so they never import a stage module. Raises ``ValueError`` on bad options.
    """
    return default_graph().get(name).Config.model_validate(stages_section.get(name, {}))
