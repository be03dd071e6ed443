//! The crate's error type.

/// Errors of the quadrotor library. Every bad input ends here; nothing panics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QuadError {
    /// The configured payload makes the take-off mass exceed the airframe limit.
    #[error("take-off mass {mass_kg:.2} kg exceeds the limit of {limit_kg:.2} kg")]
    Overweight {
        /// Requested take-off mass.
        mass_kg: f64,
        /// Maximum take-off mass of the airframe.
        limit_kg: f64,
    },
    /// A numeric parameter is out of its valid range (or not finite).
    #[error("invalid parameter `{name}` = {value}: {why}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Offending value.
        value: f64,
        /// What was expected.
        why: &'static str,
    },
    /// The 2-D path or its pass spans are malformed.
    #[error("bad path: {0}")]
    BadPath(String),
    /// A reference point lies outside the map bounds.
    #[error("reference point ({x:.2}, {y:.2}) leaves the map bounds")]
    ReferenceOutOfMap {
        /// East coordinate, m.
        x: f64,
        /// North coordinate, m.
        y: f64,
    },
    /// The terrain model returned a non-finite height.
    #[error("terrain height is not finite at ({x:.2}, {y:.2})")]
    BadTerrain {
        /// East coordinate, m.
        x: f64,
        /// North coordinate, m.
        y: f64,
    },
    /// The MPC problem could not be built (clarabel refused it).
    #[error("MPC setup failed: {0}")]
    MpcSetup(String),
    /// A state or command contained NaN or infinity.
    #[error("non-finite value in {0}")]
    NonFinite(&'static str),
}

/// Why one MPC step produced no usable command (the controller then falls back).
#[derive(Debug, Clone, PartialEq, thiserror::Error, serde::Serialize)]
pub enum MpcFailure {
    /// clarabel proved the QP infeasible for this initial state.
    #[error("QP infeasible ({0})")]
    Infeasible(String),
    /// clarabel stopped without a solution (iteration limit, numerical trouble).
    #[error("QP not solved ({0})")]
    NotSolved(String),
    /// The measured state or the reference was not finite.
    #[error("non-finite input to the MPC")]
    NonFiniteInput,
    /// Updating the solver's vectors was refused.
    #[error("solver update refused: {0}")]
    Update(String),
}
