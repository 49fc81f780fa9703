"""The plant: k arms welded to one load in a discrete (SAP) MultibodyPlant.

``cooperative_plant`` builds it from a scenario, ``arm_model`` reads an arm's
kinematic/inertial chain from a plant, ``initial_configuration`` solves the closed
chain's initial posture, ``damping`` reads the arms' mass matrices at their nominal
postures (the default damping gains and their check), ``drake_reference`` evaluates
Drake's own dynamics (the exact reference of the regressors).
"""
