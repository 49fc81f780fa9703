"""The application layer: the whole closed loop (``simulation``), its summary and plots
(``reporting``), the 3-D replay, the fault study, the experiments, the benchmark and
the command line (``cli``).
"""
