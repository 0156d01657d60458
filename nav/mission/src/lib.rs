//! The mission and the one control loop.
