"""The twin fitted to a machine: logs of a real (or simulated) machine, their open-loop replay
through the twin, bounded least squares on the residuals (`mujoco.sysid`), the designed
excitation experiments that make the logs informative, and the report of a calibration.

Fitting changes only the twin's truth parameters (the scenario's ``plant`` section), never
a controller's design model.
"""
