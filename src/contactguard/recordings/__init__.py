"""Recordings: the in-memory :class:`~contactguard.recordings.session.Session`,
its MCAP (``mcap_io``) and CSV-folder (``csv_io``) writers and readers, and
``ingest``, which reads a whole source folder into the Parquet tables of
``docs/architecture.md``. What is repaired and what is refused:
``docs/recordings.md``."""
