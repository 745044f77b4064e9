"""What a reader saw while streaming a log (filled in as it goes; read it after the loop)."""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field


@dataclass
class ReadStats:
    format: str = ""
    #: the scan source actually read: a CARMEN message type (FLASER, ROBOTLASER1, ...) or a bag topic
    scan_topic: str | None = None
    odom_topic: str | None = None
    #: every message type / topic seen with its count (CARMEN: line keywords; bags: topic → count)
    messages: Counter = field(default_factory=Counter)
    #: topic → message type (bags only)
    topic_types: dict = field(default_factory=dict)
    n_scans: int = 0
    n_odom: int = 0
    #: malformed records skipped under ``skip_bad`` and the first few reasons
    skipped: int = 0
    skipped_examples: list = field(default_factory=list)
    #: CARMEN PARAM values as read (strings)
    params: dict = field(default_factory=dict)
    laser_offset_source: str = ""

    def skip(self, err: Exception, keep: int = 5) -> None:
        self.skipped += 1
        if len(self.skipped_examples) < keep:
            self.skipped_examples.append(str(err))
