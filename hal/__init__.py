"""Hardware abstraction layer: drivers for the motors (ODrive CAN), the ultrasonic range sensors
(A02YYUW serial) and the camera (OpenCV), each behind a small interface with a backend chosen by
configuration, each reporting `hal.health.Health`. Drivers convert to SI units at this boundary.
"""
