"""Wrapper of ``python -m mjmanip.benchmarks.ik`` (the benchmark lives in the package)."""
from mjmanip.benchmarks.ik import main

if __name__ == "__main__":
    raise SystemExit(main())
