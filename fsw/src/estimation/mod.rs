//! Onboard COM identification (paper section 3).
