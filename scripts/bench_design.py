"""Wrapper of ``python -m mjmanip.benchmarks.design`` (the benchmark lives in the package)."""
from mjmanip.benchmarks.design import main

if __name__ == "__main__":
    raise SystemExit(main())
