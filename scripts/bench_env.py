"""Wrapper of ``python -m mjmanip.benchmarks.env`` (the benchmark lives in the package)."""
from mjmanip.benchmarks.env import main

if __name__ == "__main__":
    raise SystemExit(main())
