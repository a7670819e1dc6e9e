"""Arm backends: one ``ArmBackend`` protocol, implemented by the MuJoCo simulation and by
adapters for real arms. The runner talks to arms through this protocol and nothing else."""

from study.arms.base import ArmBackend, ArmCapabilities, ArmState, ImpedanceCommand, StopReason

__all__ = ["ArmBackend", "ArmCapabilities", "ArmState", "ImpedanceCommand", "StopReason"]
