"""Recording sessions as MCAP: record, info, replay, export, plot (DESIGN §8).

:class:`Recorder` is what a deployment embeds; the ``genomz`` command's recording verbs are in
:mod:`genomz.cli.record`. The file layout is described in :mod:`genomz.record.layout`.
"""

from genomz.record.layout import META_DEPLOYMENT, META_GAPS, META_INTERFACE, META_RECORDING
from genomz.record.writer import Recorder, RecordingStats, default_key_exprs

__all__ = ["Recorder", "RecordingStats", "default_key_exprs", "META_DEPLOYMENT",
           "META_GAPS", "META_INTERFACE", "META_RECORDING"]
