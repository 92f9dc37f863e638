"""Benchmarks: MotionBenchMaker problems (:mod:`~varplan_pin.bench.mbm`),
records and summaries (:mod:`~varplan_pin.bench.records`), process-pool and
Dask batches (:mod:`~varplan_pin.bench.batch`), Method I against Method II
(:mod:`~varplan_pin.bench.compare`) and peer planners such as OMPL
(:mod:`~varplan_pin.bench.peers`).
"""
