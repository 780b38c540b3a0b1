"""Performance harness; ``semgpbd bench`` runs :func:`benchmarks.suite.run_all`."""
