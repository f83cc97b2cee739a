"""Wrapper of ``python -m mjmanip.benchmarks.model`` (the benchmark lives in the package)."""
from mjmanip.benchmarks.model import main

if __name__ == "__main__":
    raise SystemExit(main())
