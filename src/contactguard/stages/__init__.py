"""One thin entry point per DVC stage: ``contactguard stage NAME`` calls
``contactguard.stages.NAME.main()``, which reads params, calls the library and
writes its outputs atomically."""

STAGES = ("simulate", "ingest", "label", "align", "tune", "tune_table", "train", "evaluate")
