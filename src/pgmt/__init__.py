"""pgmt: perceptive general motion tracking for the Unitree G1."""

__version__ = "0.1.0"
