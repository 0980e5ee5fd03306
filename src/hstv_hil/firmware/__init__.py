"""The controller as ECU software: the portable C core (``c/``), the header generated from the
calibration and controller configuration, and its host build for software-in-the-loop."""
