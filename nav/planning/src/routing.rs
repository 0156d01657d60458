//! Crowd-aware routing.
