"""`rip-eval`: the seed paper's Table III metrics, plots and a robustness sweep for any policy on any plant."""
