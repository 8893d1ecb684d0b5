"""The benchmark protocol: matrix runner, results store, metrics, statistics, plots and report."""
