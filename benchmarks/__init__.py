"""quadrl's benchmark apparatus, outside the product: it imports the library, never
patches it. Entry points: ``python scripts/bench_env.py`` (:mod:`benchmarks.env`) and
``python scripts/bench_train.py`` (:mod:`benchmarks.train`); both write their sections of
``docs/benchmarks.md`` (:mod:`benchmarks.doc`).

- :mod:`benchmarks.env`: env-steps/s of the dynamics, the env, the SAS env, a plain loop.
- :mod:`benchmarks.threshold`: the control-quality threshold, scored by quadrl's evaluation.
- :mod:`benchmarks.runs`: training runs watched until the threshold (quadrl and peers).
- :mod:`benchmarks.throughput`, :mod:`benchmarks.profiling`: frames/s and cProfile of the
  training loop.
- :mod:`benchmarks.train`: the training benchmark's command line and report.
- :mod:`benchmarks.peers`: reference PPO implementations on the same task.
"""
