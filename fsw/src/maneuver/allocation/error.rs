//! Why an allocation fails: the allocator's, its simplex's and its
//! callers' one error type.

/// Allocation failures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum AllocationError {
    /// No thrusters, too many, or a non-finite / non-positive spec.
    BadLayout,
    /// The wanted wrench is non-finite.
    NonFinite,
    /// The layout cannot produce this wrench direction with push-only thrust.
    Infeasible,
    /// The simplex did not finish within its iteration budget.
    IterationBudget,
}

impl core::fmt::Display for AllocationError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadLayout => f.write_str(
                "allocation: no thrusters, more than 16, or a non-finite or non-positive thruster",
            ),
            Self::NonFinite => f.write_str("allocation: wanted wrench not finite"),
            Self::Infeasible => f.write_str(
                "allocation: the layout cannot make this wrench direction with push-only thrust",
            ),
            Self::IterationBudget => {
                f.write_str("allocation: simplex did not finish within its iteration budget")
            }
        }
    }
}

impl core::error::Error for AllocationError {}
