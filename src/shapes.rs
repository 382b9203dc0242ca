//! Shapes built in code (stub: being written).
