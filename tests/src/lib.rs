//! Cross-crate integration tests live in `tests/tests/`; this library holds
//! only helpers they share.
