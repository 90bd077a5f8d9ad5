//! Truth models of the two-spacecraft constellation (SPEC.md "Truth models").
