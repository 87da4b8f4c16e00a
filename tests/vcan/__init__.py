"""The `vcan`-marked suite: real kernel SocketCAN on vcan0 (run it with scripts/vcan-test)."""
