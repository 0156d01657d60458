//! The safety layer: the last word on every command.
