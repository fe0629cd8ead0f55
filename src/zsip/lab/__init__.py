"""The lab: a real Franka Panda with RealSense cameras — configuration (``lab.yaml``), rigs, calibration procedures.

Layer: above the agent (it may use robot, perception, sim, tasks, agent and
vlm), below eval and the command line (``zsip ask``, ``zsip calibrate``).
"""
