"""Wrapper of ``python -m mjmanip.benchmarks.vision`` (the benchmark lives in the package)."""
from mjmanip.benchmarks.vision import main

if __name__ == "__main__":
    raise SystemExit(main())
