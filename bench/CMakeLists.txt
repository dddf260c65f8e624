# Benchmarks arrive with the performance issue.
