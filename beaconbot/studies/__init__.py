"""Studies over many runs: the estimator Monte Carlo (`montecarlo`, `kinematic`, `fig6`),
closed-loop Monte Carlo on the batch engine (`montecarlo_loop`, `batch_bench`), seeded
random layouts (`layouts`), sweeps on a process pool or Ray (`sweep`), the benchmark
(`bench`), the model validation suite (`validate`, `validate_report`), the active-sensing
study (`active_sim`, `active_study`, `active_tasks`) and tracking metrics. May import
everything but the command line.
"""
