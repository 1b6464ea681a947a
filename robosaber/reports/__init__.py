"""Self-contained HTML reports: the playtest report for map designers
(:func:`~robosaber.reports.playtest.render_playtest_report`), the demo-corpus overview
(:func:`~robosaber.reports.corpus.render_corpus_report`) and the score-prediction experiments
(:func:`~robosaber.reports.psp.render_psp_report`). Figures are PNGs written next to the page
and embedded in it; reports built from synthetic numbers carry a visible banner.
"""

from robosaber.reports.corpus import render_corpus_report
from robosaber.reports.playtest import render_playtest_report
from robosaber.reports.psp import render_psp_report
from robosaber.reports.sections import hardest_sections, section_miss_rates

__all__ = ["hardest_sections", "render_corpus_report", "render_playtest_report", "render_psp_report", "section_miss_rates"]
