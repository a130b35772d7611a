"""``python -m dynfly.bench``: every hot path of dynfly measured beside its peer or the hardware's own limit.

Each section module exposes ``run(settings) -> list[Row]``; :mod:`dynfly.bench.report` prints and writes the rows,
:mod:`dynfly.bench.timing` times them (medians over repeats after warm-up), :mod:`dynfly.bench.floors` measures the
machine's limits (copy bandwidth, GEMM rate at the model's shapes) in the same run.
"""
