"""lidarcam.bench: range-error benchmarks against ground truth (KITTI labels, cone tables)."""
