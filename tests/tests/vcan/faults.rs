//! Every injected bus fault kind against the daemon's mode, fault bits and tick recording.
