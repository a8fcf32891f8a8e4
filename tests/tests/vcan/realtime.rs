//! vecu and chassisd in real time over vcan: missing or late commands, metrics against lockstep.
