"""Drake systems: the adaptive controller, the wrist wrench sensor, the internal-force
estimator, the load trajectory source and the sensor faults. Each is a LeafSystem with
named ports and an ``Add…(builder, …)`` helper.
"""
