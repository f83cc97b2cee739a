"""Wrapper of ``python -m mjmanip.benchmarks.codesign`` (the benchmark lives in the package)."""
from mjmanip.benchmarks.codesign import main

if __name__ == "__main__":
    raise SystemExit(main())
