"""Helpers of the node tests, the benchmarks and the demo that talk to running nodes."""
