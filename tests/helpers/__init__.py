"""Helpers the tests share: the CLI runner, toy bench episodes, synthetic planning worlds, the
architecture checker. Synthetic perception scenes live in the library (``workcell.bench.synthetic_scenes``),
because the benchmarks use them too and benchmarks never import the tests."""
