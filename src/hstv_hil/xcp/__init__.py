"""XCP on CAN, the master side: the A2L reader and the pyxcp session (hstv-hil xcp, hil
--xcp-measure, the window's ECU panel)."""
