"""Test helper shared by the PSP experiment and report tests: one protocol split of a synthetic study
run through the Fig. 6 ablation, the Fig. 13 embedding sweep and the baselines (the stage's table
shapes)."""

from __future__ import annotations

from dataclasses import replace

import pyarrow as pa

from robosaber.psp import protocol as P
from robosaber.psp.baselines import BASELINES
from robosaber.psp.data import select_agent_runs
from robosaber.psp.experiments import default_ablation_steps
from robosaber.psp.fit import FitConfig


def one_split_tables(study, quick: FitConfig, embed_dims: tuple[int, ...], shuffled_control: bool = True
                     ) -> tuple[pa.Table, pa.Table, pa.Table, pa.Table]:
    """``(ablation, sweep, baselines, scatter)`` of one split x fit seeds 0 and 1 (200 bootstrap draws);
    the sweep fits ``quick`` at each of ``embed_dims``; the baselines hold the per-player mean once."""
    proto = P.ProtocolConfig(n_splits=1, fit_seeds=(0, 1), n_boot=200)
    splits = P.repeated_splits(study.human_scores, study.maps.column("map_id").to_pylist(), proto)
    steps = default_ablation_steps(study.agents)
    baselines = P.baseline_methods(BASELINES, shuffled_control=shuffled_control, headroom=False)
    methods = P.ablation_methods(steps, lambda s: select_agent_runs(study.agents, s.predicate))
    methods += [P.Method(str(k), config=replace(quick, embed_dim=k)) for k in embed_dims]
    methods += [m for m in baselines if m.name != P.REFERENCE]  # the ablation already has the reference
    res = P.run_study(study.human_scores, study.agent_scores, splits, methods, quick, fit_seeds=proto.fit_seeds)
    ablation = P.summarise(P.select_methods(res, {P.REFERENCE: P.REFERENCE, **{s.name: s.name for s in steps}}),
                           "diversity_ablation", proto)
    sweep = P.summarise(P.select_methods(res, {str(k): str(k) for k in embed_dims}), "embedding_sweep", proto,
                        reference=None)
    base = P.summarise(P.select_methods(res, {m.name: m.name for m in baselines}), "baselines", proto)
    return ablation, sweep, base, P.scatter_table(res, "DeepFM")
