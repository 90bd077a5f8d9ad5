//! Calibration maneuver (paper section 2.2).
