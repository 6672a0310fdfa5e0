"""Batch runs: the bench runner, the results database, the report, the reach and perception benchmarks."""
