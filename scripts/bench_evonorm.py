"""Wrapper of ``python -m mjmanip.benchmarks.evonorm`` (the benchmark lives in the package)."""
from mjmanip.benchmarks.evonorm import main

if __name__ == "__main__":
    raise SystemExit(main())
