"""Pipeline stages, one module each; thin: read lake tables, call ``robosaber``, write lake tables.

A stage never imports another stage. ``ALL_STAGES`` lists them in declaration order; the graph orders
them by the tables they read and write.
"""

from stages.ingest_maps import IngestMaps
from stages.ingest_replays import IngestReplays
from stages.ingest_truth import IngestTruth
from stages.link_replays import LinkReplays
from stages.playtest import Playtest
from stages.psp_eval import PspEval
from stages.report_corpus import ReportCorpus
from stages.scan_inbox import ScanInbox
from stages.score_replays import ScoreReplays
from stages.train_generator import TrainGenerator
from stages.train_tracker import TrainTracker

ALL_STAGES = [ScanInbox, IngestMaps, IngestReplays, IngestTruth, LinkReplays, ScoreReplays, ReportCorpus, Playtest, PspEval, TrainGenerator,
              TrainTracker]
