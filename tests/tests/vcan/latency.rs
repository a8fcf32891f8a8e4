//! Sensor-to-command latency of chassisd over vcan beside a minimal echo program.
