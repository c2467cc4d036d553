//! Point-cloud file I/O (being written).
