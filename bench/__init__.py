"""xev-bench: real-time CAN replay and HIL bench for virtual prototyping of electrified vehicles."""

__version__ = "0.1.0"
