//! Frames (placeholder).
