//! Connection surfaces (placeholder).
