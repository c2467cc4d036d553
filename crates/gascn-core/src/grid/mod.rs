//! Adaptive grid (being written).
