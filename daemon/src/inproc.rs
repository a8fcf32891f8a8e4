//! The daemon's engine driven by the in-process scenario runner, frame for frame as over the bus.
