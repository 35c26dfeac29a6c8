"""Recording sessions as MCAP: record, info, replay, export, plot (DESIGN §8).

:class:`Recorder` is what a deployment embeds; :func:`add_verbs` gives the ``genomz`` command
its recording verbs. The file layout is described in :mod:`genomz.record.layout`.
"""

from genomz.record.layout import META_DEPLOYMENT, META_GAPS, META_INTERFACE, META_RECORDING
from genomz.record.verbs import add_verbs
from genomz.record.writer import Recorder, RecordingStats, default_key_exprs

__all__ = ["Recorder", "RecordingStats", "default_key_exprs", "add_verbs", "META_DEPLOYMENT",
           "META_GAPS", "META_INTERFACE", "META_RECORDING"]
