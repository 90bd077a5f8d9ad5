//! The truth's error type.

/// A truth configuration or call that cannot be honoured.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum TruthError {
    /// The control step is not finite and positive.
    BadStep,
    /// Inertia not symmetric positive definite (which spacecraft).
    BadInertia(&'static str),
    /// Mass not finite and positive.
    BadMass(&'static str),
    /// COM offset or box size not finite (box edges must be positive).
    BadGeometry(&'static str),
    /// A thruster with non-finite position, negative or non-finite maximum,
    /// or a direction that is not a unit vector.
    BadThruster(&'static str),
    /// Thruster misalignment or thrust-scale sigma not finite, negative,
    /// or at or above its limit (0.1 rad, 0.5).
    BadThrusterError(&'static str),
    /// A noise level negative or not finite.
    BadNoise,
    /// Orbit radius below the Earth, non-finite angles, zero separation, or
    /// a harmonic degree above 8.
    BadOrbit,
    /// SRP irradiance, Sun direction or optical coefficients invalid (they
    /// must be non-negative and sum to 1, eq. 37).
    BadSrp,
    /// A thrust command vector of the wrong length.
    ThrustLength {
        /// Thrusters in the layout.
        expected: usize,
        /// Commands given.
        got: usize,
    },
    /// A thrust command that is NaN or infinite.
    NonFiniteCommand,
}

impl core::fmt::Display for TruthError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadStep => write!(f, "control step must be finite and positive"),
            Self::BadInertia(w) => write!(f, "{w}: inertia must be symmetric positive definite"),
            Self::BadMass(w) => write!(f, "{w}: mass must be finite and positive"),
            Self::BadGeometry(w) => write!(f, "{w}: COM offset or box size invalid"),
            Self::BadThruster(w) => {
                write!(f, "{w}: thruster position, direction or maximum invalid")
            }
            Self::BadThrusterError(w) => write!(
                f,
                "{w}: thruster misalignment must be in [0, 0.1) rad and thrust-scale sigma in [0, 0.5)"
            ),
            Self::BadNoise => write!(f, "noise levels must be finite and non-negative"),
            Self::BadOrbit => write!(f, "orbit configuration invalid"),
            Self::BadSrp => write!(f, "SRP configuration invalid"),
            Self::ThrustLength { expected, got } => {
                write!(f, "expected {expected} thrust commands, got {got}")
            }
            Self::NonFiniteCommand => write!(f, "thrust command not finite"),
        }
    }
}

impl std::error::Error for TruthError {}
