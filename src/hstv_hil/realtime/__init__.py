"""The real-time runtime: pacing, the Session, telemetry, recording, controller links."""

#: The controller links a Session can close the loop through (realtime/links.py); here, in
#: the package's light module, so that the command line can offer them without loading CAN.
LINKS = ("in-process", "virtual-ecu", "sil", "can")
