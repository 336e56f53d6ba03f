//! Cross-crate integration tests of stance live in `tests/`.
