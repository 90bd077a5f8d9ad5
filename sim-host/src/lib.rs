//! comcal simulator library: truth models, sensors, and the software-in-the-loop driver.
pub mod truth;
