//! Distances and shape statistics (stub: being written).
