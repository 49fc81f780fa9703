"""Drake systems: the adaptive controller, the wrist wrench sensor, the internal-force
estimator, the load trajectory source and the sensor faults. Each is a LeafSystem with
named ports, one getter per port named after it (``get_<name>_input_port()``,
``get_<name>_output_port()``, as Drake's own systems have), its ports listed in its
docstring, and an ``Add…(builder, …)`` helper.
"""
