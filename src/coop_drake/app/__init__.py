"""The application layer: the whole closed loop (``simulation``), its summary and plots
(``reporting``), the 3-D replay, the fault study, the experiments, the benchmark, the
load's identification from a log (``identify``) and the command line (``cli``).
"""
