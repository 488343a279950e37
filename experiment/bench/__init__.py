"""Benchmarks that print median, p99 and max: the loop's ticks and the bus."""
