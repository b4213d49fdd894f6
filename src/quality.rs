//! Quality (placeholder).
