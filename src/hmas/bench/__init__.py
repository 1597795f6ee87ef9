"""``hmas bench``: benchmarks of the hot paths against their baselines."""

from hmas.bench.harness import (
    BENCH_MODULES,
    Benchmark,
    format_table,
    machine_facts,
    register_benchmark,
    run_benchmarks,
)

__all__ = ["BENCH_MODULES", "Benchmark", "format_table", "machine_facts", "register_benchmark",
           "run_benchmarks"]
