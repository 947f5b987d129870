"""Benchmarks: ``python -m icon.bench NAME`` prints progress, then one JSON object as its
last line. Benchmarks are kept apart from the tests; targets live in the issues."""
