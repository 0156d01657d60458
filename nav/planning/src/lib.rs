//! Planning (DESIGN.md, "The mission"): where to go and how to get there.
