"""Benchmarks that ship with the package: ``mjmanip bench --list`` names them, ``mjmanip bench
NAME`` (or ``python -m mjmanip.benchmarks.NAME``) runs one. They measure side by side in one run
and are never part of the test suite."""
