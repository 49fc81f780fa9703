"""Configuration: the scenario file schema (YAML) and its validation.

``scenario`` (the whole file), ``controller_config`` (its ``controller:`` section and
the mapping to :class:`~coop_drake.law.gains.ControllerGains`), ``trajectory_config``,
``fault_config``, ``model_files`` (the shipped models and scenarios).
"""
