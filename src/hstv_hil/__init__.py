"""hstv-hil: real-time HIL simulator of a high-speed tracked vehicle's curvilinear motion."""

__version__ = "0.1.0"
