"""In-process fleet runs, benchmarks, the paper's experiment families, tables and plots."""
