//! The transsc-rs network engine (being written).
