"""esd-replay on many recordings: a Ray driver that runs the ``esd-replay`` binary once per
procedure of a manifest (one Ray task each, retried when the process is killed, resumable) and
merges the per-procedure reports with ``esd-replay merge``."""

__version__ = "0.1.0"
