"""Wrapper of ``python -m mjmanip.benchmarks.all`` (the benchmark lives in the package)."""
from mjmanip.benchmarks.all import main

if __name__ == "__main__":
    raise SystemExit(main())
